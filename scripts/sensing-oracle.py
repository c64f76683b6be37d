#!/usr/bin/env python3
"""How far could the combined detector's arming go with a better soil
observer, or a better state observer? (docs/sensing.md "What bounds the
combined detector".) Reads a sensing study's events.csv and arms each
evaluation soil trip as the combined detector does, ln |v_y| - ln(v_crit
|cos psi|) >= margin, with v_crit taken

  --source estimate  from the observer's estimate (events.csv's
                     v_crit_hat_mps_NAME): a check that this script
                     reproduces the study's own figures at its tuned margin;
  --source soil      from the map at the run's true soil (a perfect soil
                     observer), the unit's own v_y_hat and yaw_hat;
  --source exact     from the map at the true soil, with the true lateral
                     speed and yaw (perfect pre-crash information).

An armed rollover counts as in time when its deadline comes after the
observer completes (0.3 s + 10 ms: once armed, the confirm rate is reached at
once while the vehicle still rolls outwards); an armed run that did not roll
over as a misuse fire. A run that is not armed is detected as the detector's
setting with the largest margin (fire_s_NAME_15: the fallback and the
soft-soil line, nothing armed) detects it.

    python3 scripts/sensing-oracle.py DIR [--source soil] [--detector combined] [--margins M,M] [--map studies/maps/soil-classes-yaw.csv]
"""
import argparse
import collections
import csv
import math
import os


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("dir")
    ap.add_argument("--source", choices=["estimate", "soil", "exact"], default="soil")
    ap.add_argument("--detector", default="combined")
    ap.add_argument("--map", default=os.path.join(os.path.dirname(__file__), "..", "studies", "maps", "soil-classes-yaw.csv"))
    ap.add_argument("--complete-s", type=float, default=0.31)
    ap.add_argument("--margins", help="comma-separated arming margins (ln units); default -0.10 to 0.30 in steps of 0.02")
    a = ap.parse_args()
    vmap = collections.defaultdict(dict)
    for r in csv.DictReader(open(a.map)):
        if r["model"] != "full":
            continue
        k = (float(r["c_s_npm"]), float(r["d_s_nspm"]), float(r["mu_sn"]))
        v = {"threshold": None, "rolls_at_min": 0.0}.get(r["status"], math.inf)
        vmap[k][float(r["yaw_deg"])] = float(r["v_crit_mps"]) if v is None else v

    def vcrit(k, yaw):
        ys = sorted(vmap[k])
        yaw = abs(yaw)
        if k not in vmap or yaw > ys[-1]:
            return math.inf
        for lo, hi in zip(ys, ys[1:]):
            if lo <= yaw <= hi:
                vl, vh = vmap[k][lo], vmap[k][hi]
                if math.isinf(vl) or math.isinf(vh):
                    return vl if yaw - lo < hi - yaw else vh
                return vl + (vh - vl) * (yaw - lo) / (hi - lo)
        return vmap[k][ys[0]]

    events = list(csv.DictReader(open(os.path.join(a.dir, "events.csv"))))
    last = max(int(c.rsplit("_", 1)[1]) for c in events[0] if c.startswith(f"fire_s_{a.detector}_"))
    rows = []
    for r in events:
        if r["part"] not in ("evaluation", "both") or r["label"] not in ("rollover", "misuse"):
            continue
        deadline = float(r["t_deadline_s"]) if r["t_deadline_s"] else math.inf
        unarmed = r[f"fire_s_{a.detector}_{last}"]
        unarmed = float(unarmed) if unarmed else math.inf
        margin = -math.inf
        if r["maneuver"] == "soil_trip":
            if a.source == "exact":
                yaw = float(r["yaw_deg"])
                vy = float(r["speed_mps"]) * abs(math.cos(math.radians(yaw)))
            else:
                yaw = float(r["yaw_hat_deg"])
                vy = abs(float(r["v_y_hat_mps"]))
            if a.source == "estimate":
                vc = float(r[f"v_crit_hat_mps_{a.detector}"]) if r[f"v_crit_hat_mps_{a.detector}"] else math.inf
            else:
                vc = vcrit((float(r["c_s_npm"]), float(r["d_s_nspm"]), float(r["mu_sn"])), yaw)
            den = vc * abs(math.cos(math.radians(yaw)))
            if math.isinf(den):
                margin = -math.inf
            elif den <= 0.0:
                margin = math.inf
            else:
                margin = math.log(vy / den)
        rows.append((r["label"] == "rollover", margin, deadline, unarmed))
    n_roll = sum(1 for r in rows if r[0])
    n_mis = len(rows) - n_roll
    print(f"{a.dir}: v_crit from {a.source}; evaluation part: {n_roll} rollovers, {n_mis} misuse runs")
    print("| arming margin (ln) | in time | late or missed | misuse fires |")
    print("| --- | --- | --- | --- |")
    margins = [float(x) for x in a.margins.split(",")] if a.margins else [x / 100 for x in range(-10, 31, 2)]
    for m in margins:
        intime = sum(1 for r in rows if r[0] and ((r[1] >= m and r[2] >= a.complete_s) or r[3] <= r[2]))
        mis = sum(1 for r in rows if not r[0] and (r[1] >= m or r[3] < math.inf))
        print(f"| {m:+.3f} | {intime} ({100 * intime / n_roll:.1f} %) | {n_roll - intime} | {mis} |")


if __name__ == "__main__":
    main()
