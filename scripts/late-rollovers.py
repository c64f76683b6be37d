#!/usr/bin/env python3
"""The rollovers an observer-armed detector's tuned setting does not detect
in time, on the evaluation part of a sensing study's output
(docs/sensing.md "The shipped study"): how many, whether they were armed
(their arming margin against the tuned margin, in observer sd), on which
soils, how late the fallback lines fired and when their deadlines came.

    python3 scripts/late-rollovers.py DIR [--detector combined]

DIR is what `rollmap sensing STUDY --out DIR` wrote (report.json, events.csv).
"""
import argparse
import collections
import csv
import json
import math
import statistics


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("dir")
    ap.add_argument("--detector", default="combined")
    a = ap.parse_args()
    report = json.load(open(f"{a.dir}/report.json"))
    det = next(d for d in report["detectors"] if d["name"] == a.detector)
    tuned = det["tuned"]
    margin = det["settings"][tuned]["value"]
    sigma = next(o for o in report["observers"] if o["detector"] == a.detector)["fit"]["sigma"]
    col = f"fire_s_{a.detector}_{tuned}"
    rows = [r for r in csv.DictReader(open(f"{a.dir}/events.csv")) if r["part"] == "evaluation" and r["label"] == "rollover"]

    def in_time(r):
        return r[col] != "" and float(r[col]) <= float(r["t_deadline_s"])

    late = [r for r in rows if not in_time(r)]
    print(f"{a.detector}, tuned setting {tuned} (margin {margin} sd, sd {sigma:.4f}): {len(late)} of {len(rows)} evaluation rollovers not in time")
    if not late:
        return
    vh = f"v_crit_hat_mps_{a.detector}"
    m = []
    for r in late:
        lateral = float(r[vh]) * math.cos(math.radians(abs(float(r["yaw_hat_deg"]))))
        m.append((math.log(abs(float(r["v_y_hat_mps"]))) - math.log(lateral)) / sigma)
    q = statistics.quantiles(m, n=10)
    print(f"armed (margin >= {margin} sd): {sum(x >= margin for x in m)}; arming margin 10th / 90th percentile {q[0]:.2f} / {q[-1]:.2f} sd")
    soils = collections.Counter((r["maneuver"], r["c_s_npm"], r["d_s_nspm"], r["mu_sn"]) for r in late)
    print(f"maneuvers {dict(collections.Counter(r['maneuver'] for r in late))}; {len(soils)} soils:")
    for s, k in soils.most_common():
        print(f"  c_S {s[1]} N/m, d_S {s[2]} N s/m, mu_SN {s[3]}: {k}")
    after = [float(r[col]) - float(r["t_deadline_s"]) for r in late if r[col] != ""]
    if after:
        print(f"fired after the deadline: median {statistics.median(after) * 1e3:.0f} ms (min {min(after) * 1e3:.0f}, max {max(after) * 1e3:.0f}); never fired: {len(late) - len(after)}")
    dl = statistics.median(float(r["t_deadline_s"]) for r in late)
    dl_in = statistics.median(float(r["t_deadline_s"]) for r in rows if in_time(r))
    print(f"deadline median {dl:.3f} s (rollovers in time: {dl_in:.3f} s)")


if __name__ == "__main__":
    main()
