#!/usr/bin/env python3
"""The table of a coupled scaling study: one row per rank count from DIR/N/summary.json, with the
wall time of each stage of the coupled step (timers_s), the peak memory of the busiest rank and
the efficiency (strong: T1 / (N TN); weak: T1 / TN).
    python3 jobs/coupled_scaling.py strong|weak DIR"""
import json, os, sys

mode, root = sys.argv[1], sys.argv[2]
rows = []
for n in sorted(int(d) for d in os.listdir(root) if d.isdigit()):
    p = os.path.join(root, str(n), "summary.json")
    if not os.path.exists(p):
        continue
    s = json.load(open(p))
    t = s.get("timers_s", {})
    rows.append((n, s, t))
stages = ["dem", "growth", "geometry", "retriangulation", "flow", "output", "checkpoint"]
print("ranks,grains,wall_s," + ",".join(f"{k}_s" for k in stages) + ",peak_rss_max_bytes,efficiency")
t1 = None
for n, s, t in rows:
    wall = s["wall_time_s"]
    t1 = t1 or wall
    eff = t1 / (n * wall) if mode == "strong" else t1 / wall
    print(f"{n},{s['grains']},{wall:.3f}," + ",".join(f"{t.get(k, 0.0):.3f}" for k in stages) + f",{max(s.get('peak_rss_bytes', [0]))},{eff:.3f}")
