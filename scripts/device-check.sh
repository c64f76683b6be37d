#!/usr/bin/env bash
# One command for whatever adapter is present (a real GPU, else lavapipe):
# the GPU-vs-CPU cross-check, the throughput benchmark at 1e4, 1e5 and 1e6
# instances for both models on both paths, the paper and large studies and
# the sensing study, each timed. Writes DIR/device-check.json (every
# figure) and DIR/summary.md (adapter, figures, wall times), and the
# studies' own outputs under DIR/.
#
#   bash scripts/device-check.sh --out DIR [--quick]
#
# The benchmark measures steps, not whole runs: the simulated time per
# instance shrinks with the batch (0.25 s at 1e4, 0.05 s at 1e5, 0.01 s at
# 1e6; 1000, 200 and 40 steps of 0.25 ms) so that the CPU path at 1e6 stays
# within minutes. The large study runs whole on a real GPU and as one shard
# of 50 on the software adapter (the whole of it is hours there). --quick
# (for a try of the script itself) runs the cross-check on 200 instances,
# the benchmark at 1e3/1e4 and the quick study in place of the paper and
# large ones. About 4 minutes on 2 cores with the software adapter; needs
# python3 for the summary.
set -euo pipefail
cd "$(dirname "$0")/.."
OUT="" QUICK=0
while [ $# -gt 0 ]; do
  case "$1" in
    --out) OUT="$2"; shift 2 ;;
    --quick) QUICK=1; shift ;;
    *) echo "unknown argument $1" >&2; exit 2 ;;
  esac
done
[ -n "$OUT" ] || { echo "usage: $0 --out DIR [--quick]" >&2; exit 2; }
bash scripts/setup-system.sh
cargo build --release -q
mkdir -p "$OUT"
# A copy of the binary: a rebuild while this runs does not change what it measures.
cp target/release/rollmap "$OUT/rollmap"
R="$OUT/rollmap"
T="$OUT/times.txt"
: > "$T"
# stage NAME COMMAND...: runs it with stdout into DIR/NAME.out, its wall time into times.txt.
stage() {
  local name="$1"; shift
  echo "== $name: $*" >&2
  local t0 t1
  t0=$(date +%s.%N)
  "$@" > "$OUT/$name.out"
  t1=$(date +%s.%N)
  echo "$name $(python3 -c "print(f'{$t1 - $t0:.1f}')")" >> "$T"
}
$R adapters > "$OUT/adapters.out"
if [ "$QUICK" = 1 ]; then
  stage crosscheck $R crosscheck --n 200 --json
  stage bench-1e3 $R bench --sizes 1000 --t-end-s 0.05 --repeat 1 --json
  stage bench-1e4 $R bench --sizes 10000 --t-end-s 0.01 --repeat 1 --json
  stage study-paper $R study studies/quick.toml --out "$OUT/study-paper"
  stage study-large $R study studies/quick.toml --out "$OUT/study-large" --backend cpu
else
  stage crosscheck $R crosscheck --n 2000 --json
  stage bench-1e4 $R bench --sizes 10000 --t-end-s 0.25 --repeat 1 --cpu-max 1000000 --json
  stage bench-1e5 $R bench --sizes 100000 --t-end-s 0.05 --repeat 1 --cpu-max 1000000 --json
  stage bench-1e6 $R bench --sizes 1000000 --t-end-s 0.01 --repeat 1 --cpu-max 1000000 --json
  stage study-paper $R study studies/paper-sandbed.toml --out "$OUT/study-paper"
  # The large study (100 000 cells) whole on a real GPU; on the software
  # adapter one shard of it (1/50: 2000 cells), which the summary says.
  if grep -q "^chosen: .*Cpu)" "$OUT/adapters.out"; then
    echo "shard 0/50" > "$OUT/study-large.part"
    stage study-large $R study studies/large-gpu.toml --out "$OUT/study-large" --shard 0/50
  else
    echo "whole" > "$OUT/study-large.part"
    stage study-large $R study studies/large-gpu.toml --out "$OUT/study-large"
  fi
fi
stage sensing $R sensing studies/sensing-paper.toml --out "$OUT/sensing"
python3 - "$OUT" <<'EOF'
import json, sys, os
out = sys.argv[1]
times = dict(l.split() for l in open(os.path.join(out, "times.txt")))
adapter = open(os.path.join(out, "adapters.out")).read().strip().splitlines()
chosen = next((l[len("chosen: "):] for l in adapter if l.startswith("chosen: ")), "none")
cc = json.load(open(os.path.join(out, "crosscheck.out")))
bench = [json.load(open(os.path.join(out, f"{k}.out"))) for k in sorted(times) if k.startswith("bench-")]
res = {"adapter": chosen, "wall_s": {k: float(v) for k, v in times.items()}, "crosscheck": cc, "bench": bench}
for k in ("study-paper", "study-large", "sensing"):
    res[k] = open(os.path.join(out, f"{k}.out")).read()
part_file = os.path.join(out, "study-large.part")
res["study_large_part"] = open(part_file).read().strip() if os.path.exists(part_file) else "quick study in its place"
json.dump(res, open(os.path.join(out, "device-check.json"), "w"), indent=2)
md = [f"# Device check", "", f"Adapter: {chosen}", ""]
md += ["## Cross-check (GPU f32 vs CPU f64)", "", f"{cc['n']} random instances, outcome agreement {cc['outcome_agreement']:.4f} (worst model), "
       f"{cc['near_threshold']} near their threshold, max |d phi_max| {cc['max_phi_max_err_deg']:.3f} deg", ""]
# The f32 precision of the paper's runs: the GPU against f64 (within the bound where the WGSL
# compensated sums hold; a shader compiler that folds them goes beyond it), beside its CPU f32 mirror.
for m in cc["models"]:
    p = m["precision"]
    verdict = "within" if p["within_bound"] else "BEYOND"
    md.append(f"- {m['model']}: paper runs' roll rate vs f64, GPU {p['gpu_vs_f64_max_gyro_x_radps']:.2e} rad/s "
              f"({verdict} {p['bound_radps']:.1e}), CPU f32 {p['cpu_f32_vs_f64_max_gyro_x_radps']:.2e} rad/s (ratio {p['ratio']:.2f})")
md.append("")
md += ["## Throughput", "", "| model | path | instances | steps | instance-steps/s | wall s |", "|---|---|---|---|---|---|"]
for b in bench:
    for r in b["results"]:
        md.append(f"| {r['model']} | {r['backend']} | {r['n']} | {b['steps_per_instance']} | {r['instance_steps_per_s']:.3e} | {r['elapsed_s']:.2f} |")
md += ["", "| model | instances | GPU/CPU |", "|---|---|---|"]
for b in bench:
    for r in b["ratios"]:
        md.append(f"| {r['model']} | {r['n']} | {r['gpu_over_cpu']:.2f} |")
md += ["", f"Large study: {res['study_large_part']}.", ""]
for k in ("study-paper", "study-large", "sensing"):
    md += [f"### {k}", "", "```", res[k].strip()[-1500:], "```", ""]
md += ["## Wall times", "", "| stage | s |", "|---|---|"] + [f"| {k} | {v} |" for k, v in times.items()]
open(os.path.join(out, "summary.md"), "w").write("\n".join(md) + "\n")
print("\n".join(md))
EOF
