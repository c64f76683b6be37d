#!/usr/bin/env bash
# Does a calibration's prediction cover the truth when the data come from
# physics the calibration does not have? (docs/calibration.md "Predictive
# uncertainty".) For each kind of generator below: the generator's own
# critical speeds at yaw 0/10/20/30 deg (the truth), a 4-run series (two
# speeds bracketing the generator's critical speed at yaw 0, at yaw 0 and
# 30 deg), `rollmap calibrate` (the whole effects library), `rollmap predict`
# on a 1 km/h grid; then per (series, yaw) whether the 90 % interval covers
# the truth and its width, and the Brier score of P(rollover) over the grid.
#
#   bash scripts/predictive-coverage.sh --out DIR [--kinds tire,cog,two_effects,step,simplified,own] [--seeds 11,12]
#
# Writes DIR/coverage.csv and DIR/coverage.md; needs python3 for the tally.
# About 3-6 minutes per kind on 2 cores with the software adapter.
set -euo pipefail
cd "$(dirname "$0")/.."
OUT="" KINDS="tire,cog,two_effects,step,simplified,own" SEEDS=11
while [ $# -gt 0 ]; do
  case "$1" in
    --out) OUT="$2"; shift 2 ;;
    --kinds) KINDS="$2"; shift 2 ;;
    --seeds) SEEDS="$2"; shift 2 ;;
    *) echo "unknown argument $1" >&2; exit 2 ;;
  esac
done
[ -n "$OUT" ] || { echo "usage: $0 --out DIR [--kinds ...] [--seeds S,S]" >&2; exit 2; }
cargo build --release -q
mkdir -p "$OUT/gen"
# A copy of the binary: a rebuild while this runs does not change what it measures.
cp target/release/rollmap "$OUT/rollmap"
R="$OUT/rollmap"
V=studies/vehicles/scaled-suv.toml
# Another tire: vertical stiffness +10 % (+15 % at 2 F_zN), damping +25 %, lateral friction +3 %.
sed -e 's/^vertical_stiffness_at_nom_npm = 10000.0/vertical_stiffness_at_nom_npm = 11000.0/' \
    -e 's/^vertical_stiffness_at_2nom_npm = 10000.0/vertical_stiffness_at_2nom_npm = 11500.0/' \
    -e 's/^vertical_damping_nspm = 20.0/vertical_damping_nspm = 25.0/' \
    -e 's/^fm_n = \[35.0, 60.0\]/fm_n = [36.0, 62.0]/' -e 's/^fs_n = \[34.0, 59.0\]/fs_n = [35.0, 61.0]/' "$V" > "$OUT/gen/tire.toml"
# A vehicle parameter the calibration has wrong: the CoG 4 % higher.
sed -e 's/^cog_height_m = 0.136/cog_height_m = 0.1414/' "$V" > "$OUT/gen/cog.toml"
cp "$V" "$OUT/gen/nominal.toml"
# Two effects at once (the library's families have one each).
printf 'name = "two-effects"\nc_s_npm = 4000.0\nd_s_nspm = 500.0\nmu_sn = 0.012\n[effects]\nk_v_spm = 0.15\nk_b_npm2 = 2.0e5\n' > "$OUT/gen/two_effects-soil.toml"
echo "kind,seed,yaw_deg,truth_kmh,p05_kmh,median_kmh,p95_kmh,posterior_p05_kmh,posterior_p95_kmh,covered,posterior_covered,width_kmh,brier,chosen_effect,model_error_kmh,calibrate_s" > "$OUT/coverage.csv"
for SEED in ${SEEDS//,/ }; do
for kind in ${KINDS//,/ }; do
  veh="$OUT/gen/nominal.toml" soil="studies/soils/paper-sandbed.toml" dt=() gen=()
  case "$kind" in
    tire) veh="$OUT/gen/tire.toml" ;;
    cog) veh="$OUT/gen/cog.toml" ;;
    two_effects) soil="$OUT/gen/two_effects-soil.toml" ;;
    step) dt=(--dt-s 0.00005) ;;
    simplified) gen=(--generator-model simplified) ;;
    own) ;;
    *) echo "unknown kind $kind" >&2; exit 2 ;;
  esac
  echo "== $kind: truth" >&2
  truths=()
  for yaw in 0 10 20 30; do
    t=$("$R" critical --vehicle "$veh" --soil "$soil" "${dt[@]}" --model "$( [ "$kind" = simplified ] && echo simplified || echo full )" --yaw-deg $yaw --from-mps 2 --to-mps 11 --resolution-mps 0.001 --json | python3 -c 'import json,sys; j=json.load(sys.stdin); v=j.get("v_crit_mps"); print("" if v is None else v*3.6)')
    truths+=("$t")
  done
  [ -n "${truths[0]}" ] || { echo "$kind: the generator does not roll over at yaw 0 up to 11 m/s; skipped" >&2; continue; }
  read -r hi lo < <(python3 -c "v=${truths[0]}; print(round(v+2.5), round(v-2.5))")
  series="$OUT/series-$kind-$SEED"
  "$R" synth-series --out "$series" --vehicle "$veh" --soil "$soil" "${dt[@]}" "${gen[@]}" --speeds-kmh "$hi,$lo" --yaw-deg 0,30 --seed "$SEED" >&2
  # The calibration assumes the nominal vehicle, as a user would.
  sed -i 's|^vehicle = .*|vehicle = "scaled-suv"|' "$series/series.toml"
  echo "== $kind: calibrate ($hi, $lo km/h at yaw 0 and 30)" >&2
  t0=$(date +%s.%N)
  "$R" calibrate "$series" --out "$OUT/cal-$kind-$SEED" >&2
  t1=$(date +%s.%N)
  "$R" predict "$OUT/cal-$kind-$SEED" --from-kmh 8 --to-kmh 36 --step-kmh 1 --yaw-deg 0,10,20,30 --json > "$OUT/predict-$kind-$SEED.json"
  python3 - "$kind" "$SEED" "$OUT/predict-$kind-$SEED.json" "$OUT/cal-$kind-$SEED/report.json" "$(python3 -c "print($t1-$t0)")" "${truths[@]}" >> "$OUT/coverage.csv" <<'EOF'
import json, sys
kind, seed, pred, rep, wall = sys.argv[1:6]
truths = sys.argv[6:]
p = json.load(open(pred)); r = json.load(open(rep))
chosen = r.get("chosen_effect") or "none"
for v, t in zip(p["v_crit"], truths):
    yaw = v["yaw_deg"]
    truth = float(t) if t else float("inf")
    lo, hi = v["p05_kmh"], v["p95_kmh"]
    # A null quantile lies outside the grid: below it where most samples
    # roll at the lowest speed, above it where most do not roll within it;
    # with neither (no sample with a threshold) it covers nothing.
    def side(x):
        if x is not None:
            return x
        if v["below_grid"] > 0.5:
            return float("-inf")
        if v["above_grid"] > 0.5:
            return float("inf")
        return float("nan")
    lo_, hi_ = side(lo), side(hi)
    plo, phi = v["posterior_p05_kmh"], v["posterior_p95_kmh"]
    covered = lo_ <= truth <= hi_
    pc = plo is not None and phi is not None and plo <= truth <= phi
    cells = [c for c in p["cells"] if c["yaw_deg"] == yaw and c["p_rollover"] is not None]
    brier = sum((c["p_rollover"] - (1.0 if c["speed_kmh"] >= truth else 0.0)) ** 2 for c in cells) / max(len(cells), 1)
    f = lambda x: "" if x is None else f"{x:.3f}"
    width = (hi - lo) if (lo is not None and hi is not None) else float("inf")
    me = v.get("model_error_sd_kmh")
    print(f"{kind},{seed},{yaw},{truth:.3f},{f(lo)},{f(v['median_kmh'])},{f(hi)},{f(plo)},{f(phi)},{int(covered)},{int(pc)},{width:.3f},{brier:.4f},{chosen},{f(me)},{float(wall):.0f}")
EOF
done
done
python3 - "$OUT/coverage.csv" > "$OUT/coverage.md" <<'EOF'
import csv, sys, statistics
rows = list(csv.DictReader(open(sys.argv[1])))
print("| kind | yaw [deg] | truth [km/h] | 90 % interval [km/h] | covered | posterior alone | covered | width [km/h] | Brier | effect | model error [km/h] | calibrate [s] |")
print("| --- | --- | --- | --- | --- | --- | --- | --- | --- | --- | --- | --- |")
for r in rows:
    print(f"| {r['kind']} | {r['yaw_deg']} | {r['truth_kmh']} | [{r['p05_kmh']}, {r['p95_kmh']}] | {'yes' if r['covered']=='1' else 'NO'} | [{r['posterior_p05_kmh']}, {r['posterior_p95_kmh']}] | {'yes' if r['posterior_covered']=='1' else 'no'} | {r['width_kmh']} | {r['brier']} | {r['chosen_effect']} | {r['model_error_kmh']} | {r['calibrate_s']} |")
for label, sel in [("other physics", lambda r: r["kind"] != "own"), ("own model", lambda r: r["kind"] == "own")]:
    rs = [r for r in rows if sel(r)]
    if not rs:
        continue
    cov = sum(int(r["covered"]) for r in rs)
    pcov = sum(int(r["posterior_covered"]) for r in rs)
    w = statistics.median(float(r["width_kmh"]) for r in rs)
    b = statistics.mean(float(r["brier"]) for r in rs)
    print(f"\n{label}: {len(rs)} rows, predictive 90 % interval covers the truth in {cov} ({100*cov/len(rs):.0f} %), posterior alone in {pcov}; median width {w:.2f} km/h; mean Brier {b:.4f}")
EOF
cat "$OUT/coverage.md"
