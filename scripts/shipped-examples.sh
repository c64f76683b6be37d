#!/usr/bin/env bash
# Each shipped example series (studies/measured/*) calibrated with the whole
# effects library and predicted at yaw 0/10/30 deg: chosen effect, model
# error, the 90 % v_crit intervals, the held-out outcomes, and the
# calibration's wall time with the time of each stage (docs/calibration.md
# "How long a calibration takes").
#
#   bash scripts/shipped-examples.sh --out DIR [--only synthetic-baseline,synthetic-bulldozing]
#
# Writes DIR/examples.md; needs python3 for the table (TABLE_ONLY=1 remakes
# it from DIR without calibrating again). About 1-3 minutes per
# example on 2 cores with the software adapter.
set -euo pipefail
cd "$(dirname "$0")/.."
OUT="" ONLY=""
while [ $# -gt 0 ]; do
  case "$1" in
    --out) OUT="$2"; shift 2 ;;
    --only) ONLY="$2"; shift 2 ;;
    *) echo "unknown argument $1" >&2; exit 2 ;;
  esac
done
[ -n "$OUT" ] || { echo "usage: $0 --out DIR [--only NAME,NAME]" >&2; exit 2; }
cargo build --release -q
mkdir -p "$OUT"
# A copy of the binary: a rebuild while this runs does not change what it measures.
cp target/release/rollmap "$OUT/rollmap"
R="$OUT/rollmap"
names=()
for d in studies/measured/*/; do
  n=$(basename "$d")
  if [ -z "$ONLY" ] || [[ ",$ONLY," == *",$n,"* ]]; then names+=("$n"); fi
done
for n in "${names[@]}"; do
  [ -n "${TABLE_ONLY:-}" ] && break
  echo "== $n" >&2
  rm -rf "$OUT/$n"
  "$R" calibrate "studies/measured/$n" --out "$OUT/$n" > "$OUT/$n.log" 2>&1
  "$R" predict "$OUT/$n" --from-kmh 10 --to-kmh 40 --step-kmh 0.5 --yaw-deg 0,10,30 --json > "$OUT/$n-predict.json" 2>> "$OUT/$n.log"
done
python3 - "$OUT" "${names[@]}" > "$OUT/examples.md" <<'PY'
import json, sys
out, names = sys.argv[1], sys.argv[2:]
print("| example | chosen effect | model error [km/h] | v_crit 90 % at yaw 0 / 10 / 30 [km/h] | held-out outcomes | calibrate [s] | time per stage [s] |")
print("| --- | --- | --- | --- | --- | --- | --- |")
for n in names:
    r = json.load(open(f"{out}/{n}/report.json"))
    p = json.load(open(f"{out}/{n}-predict.json"))
    me = r.get("model_error") or {}
    sd = me.get("vcrit_sd_mps")
    iv = []
    for v in p["v_crit"]:
        # An end outside the predicted grid (10-40 km/h) is None.
        lo, hi = v.get("p05_kmh"), v.get("p95_kmh")
        if lo is None and hi is None:
            # Most samples' thresholds beyond the grid, or none claimed.
            if v.get("above_grid", 0) > 0.5:
                iv.append(">40 (above the grid)")
            elif v.get("below_grid", 0) > 0.5:
                iv.append("<10 (below the grid)")
            else:
                iv.append("no threshold")
        else:
            iv.append(f"{'<10' if lo is None else f'{lo:.2f}'}-{'>40' if hi is None else f'{hi:.2f}'}")
    ho = (r.get("held_out_outcomes") or {}).get("final") or []
    hits = sum(1 for h in ho if h.get("predicted_rolled_over") is not None and h["predicted_rolled_over"] == h.get("measured_rolled_over"))
    stages = ", ".join(f"{s['stage']} {s['wall_s']:.1f}" for s in r.get("stage_times", []))
    eff = r.get("chosen_effect") or "none"
    print(f"| {n} | {eff} | {'-' if sd is None else f'{sd * 3.6:.2f}'} | {' / '.join(iv)} | {hits} of {len(ho)} | {r.get('wall_s', 0):.1f} | {stages} |")
PY
cat "$OUT/examples.md"
