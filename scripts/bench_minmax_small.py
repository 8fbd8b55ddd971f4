#!/usr/bin/env python3
"""Min-max on generated 45-60-waypoint rugged-terrain instances (issue 15's second target).

    python3 scripts/bench_minmax_small.py [--time-limit 60] [--exe PATH] [--out results/bench/minmax_small.csv]
                                          [--no-pyvrp] [--reuse-pyvrp]

Six instances, generated deterministically: irregular survey areas (a grid of 130 m cells cut to an
ellipse with a seeded notch) over rugged terrain (three superposed sine ridges of 60, 35 and 15 m
plus a seeded cliff step of 40 m), waypoints 150 m above ground, the depot off the area's edge,
3 or 4 UAVs and a route bound D = 1.3 x (the single tour estimate / m + the depot round trip).
Each `terraplan solve --objective minmax --formulation bisection` runs as its own process; the CSV
has one row per solve: wall time against the limit, max RSS, status, objective, bound and its
source, gap, the column-generation stage's seconds and steps, and the checker's verdict. The
instances and each solve's JSON go to <out stem>/ (not committed). Branch-and-price's share is in
`bp_nodes` (nodes over all its steps) and `bp_proofs` (steps it decided by branching).

PyVRP (`pip install pyvrp`) gets the same time limit for its min-max by bisection on
`max_distance` (scripts/bench_scale.py's `pyvrp_minmax`), cached beside the instances
(`<name>_pyvrp_minmax_<T>s.json`; `--reuse-pyvrp` reads them back): `pyvrp_same_time` and
`vs_pyvrp` (our objective / PyVRP's − 1) say whether the incumbent or the bound holds the gap.
"""
import argparse
import csv
import json
import math
import os
import random
import subprocess
import sys
import time

HERE = os.path.dirname(os.path.abspath(__file__))
sys.path.insert(0, HERE)
from pyvrp_compare import write_rows  # noqa: E402  (atomic CSV writer shared by the bench scripts)
from bench_scale import pyvrp_reference  # noqa: E402  (PyVRP's min-max by bisection, cached)

# name, cols, rows, uavs, seed
SCENES = [
    ("rugged45", 8, 8, 3, 1),
    ("rugged48", 9, 8, 3, 2),
    ("rugged52", 9, 9, 4, 3),
    ("rugged55", 10, 8, 3, 4),
    ("rugged58", 10, 9, 4, 5),
    ("rugged60", 10, 10, 4, 6),
]
CELL = 130.0


def generate(name, cols, rows, m, seed, target):
    rnd = random.Random(seed)
    ph = [rnd.uniform(0, 2 * math.pi) for _ in range(4)]
    step_x = rnd.uniform(0.3, 0.7) * cols * CELL

    def z(x, y):
        cliff = 40.0 if x > step_x + 0.3 * (y - rows * CELL / 2) else 0.0
        return (200 + 60 * math.sin(x / 380 + ph[0]) * math.cos(y / 290 + ph[1])
                + 35 * math.sin(x / 160 + ph[2] + y / 210) + 15 * math.cos(y / 85 + ph[3]) + cliff)

    cx, cy = (cols - 1) / 2, (rows - 1) / 2
    notch = (rnd.uniform(0, cols - 1), rnd.uniform(0, rows - 1))
    cells = []
    for r in range(rows):
        for c in range(cols):
            inside = ((c - cx) / (cx + 0.6)) ** 2 + ((r - cy) / (cy + 0.6)) ** 2 <= 1.0
            notched = abs(c - notch[0]) + abs(r - notch[1]) < 1.6
            if inside and not notched:
                cells.append((c, r))
    # trim or keep to the target count deterministically (drop the cells farthest from the centre)
    cells.sort(key=lambda t: ((t[0] - cx) ** 2 + (t[1] - cy) ** 2, t))
    cells = cells[:target]
    wps = [[c * CELL, r * CELL, z(c * CELL, r * CELL) + 150.0] for c, r in cells]
    depot = [-120.0, cy * CELL, z(-120.0, cy * CELL) + 2.0]
    pts = [depot] + wps
    data = [math.dist(a, b) for a in pts for b in pts]
    far = max(math.dist(depot, w) for w in wps)
    d_max = 1.3 * (len(wps) * CELL / m + 2 * far)
    return {"name": name, "depot": depot, "waypoints": wps, "waypoint_ids": list(range(1, len(wps) + 1)),
            "fleet": {"uavs": m, "route_bound_m": round(d_max, 1), "speed_mps": 10.0},
            "dist": {"size": len(pts), "data": data}}


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--time-limit", type=float, default=60.0)
    ap.add_argument("--exe", default=os.environ.get("TERRAPLAN", "terraplan"))
    ap.add_argument("--out", default="results/bench/minmax_small.csv")
    ap.add_argument("--no-pyvrp", action="store_true")
    ap.add_argument("--reuse-pyvrp", action="store_true")
    a = ap.parse_args()
    stem = os.path.splitext(a.out)[0]
    os.makedirs(stem, exist_ok=True)
    rows = []
    for name, cols, nrows, m, seed in SCENES:
        target = int(name.replace("rugged", ""))
        inst = generate(name, cols, nrows, m, seed, target)
        n = len(inst["waypoints"])
        ipath = os.path.join(stem, f"{name}.json")
        with open(ipath, "w") as f:
            json.dump(inst, f)
        out_json = os.path.join(stem, f"{name}_minmax.json")
        t0 = time.time()
        with open(out_json, "w") as out, open(out_json + ".stderr", "w") as err:
            p = subprocess.Popen([a.exe, "solve", ipath, "--objective", "minmax", "--formulation", "bisection",
                                  "--time-limit", str(a.time_limit)], stdout=out, stderr=err)
            _, status, ru = os.wait4(p.pid, 0)
        wall = time.time() - t0
        ok = os.waitstatus_to_exitcode(status) == 0
        r = json.load(open(out_json)) if ok else {}
        steps = r.get("colgen") or []
        row = {
            "instance": name, "waypoints": n, "uavs": m, "route_bound_m": inst["fleet"]["route_bound_m"],
            "time_limit_s": a.time_limit, "wall_s": round(wall, 2), "max_rss_mb": round(ru.ru_maxrss / 1024.0, 1),
            "status": r.get("status", f"exit {os.waitstatus_to_exitcode(status)}"),
            "objective": r.get("objective_value"), "bound": r.get("bound"), "bound_source": r.get("bound_source"),
            "gap": r.get("gap"), "heuristic_objective": r.get("heuristic_objective"),
            "colgen_incumbent": r.get("colgen_incumbent"), "colgen_seconds": r.get("colgen_seconds"),
            "colgen_steps": len(steps), "checked": r.get("checked"),
            "bp_nodes": sum(st.get("nodes", 1) for st in steps if st.get("nodes", 1) > 1
                            or st["verdict"]["verdict"] in ("branched", "improved")),
            "bp_proofs": sum(1 for st in steps if st["verdict"]["verdict"] == "branched"),
        }
        if not a.no_pyvrp:
            cache = os.path.join(stem, f"{name}_pyvrp_minmax_{int(a.time_limit)}s.json")
            pv = pyvrp_reference(inst, "minmax", a.time_limit, 0, cache, a.reuse_pyvrp)
            row["pyvrp_same_time"] = pv
            obj = row["objective"]
            row["vs_pyvrp"] = round(obj / pv - 1.0, 5) if (pv and obj) else None
        rows.append(row)
        print(f"{name}: n={n} m={m} {row['status']} obj={row['objective']} bound={row['bound']} "
              f"({row['bound_source']}) gap={row['gap']} wall={row['wall_s']}s pyvrp={row.get('pyvrp_same_time')}", flush=True)
    write_rows(a.out, rows)


if __name__ == "__main__":
    main()
