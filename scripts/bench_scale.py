#!/usr/bin/env python3
"""Routing at survey scale: n = 306, 729 and 1,024 waypoints, 6-15 UAVs, both objectives.

    python3 scripts/bench_scale.py [--time-limit 60] [--exe PATH] [--out results/bench/scale.csv]
                                   [--no-pyvrp]

Generates three rugged-terrain grid instances deterministically (130 m cells at 150 m over three
superposed sine ridges of 40, 25 and 10 m, the depot 140 m off one corner; Instance JSON files in
<out stem>/), runs `terraplan solve` on each for min-sum (two-commodity) and min-max (bisection)
as separate processes, recording wall time and max RSS (os.wait4), and PyVRP (`pip install
pyvrp`, as in scripts/pyvrp_compare.py) for min-sum with the same time limit. One CSV row per
solve. The solve JSON is kept beside the instances.
"""

import argparse
import json
import math
import os
import random
import subprocess
import sys
import time

HERE = os.path.dirname(os.path.abspath(__file__))
SCENES = [  # name, cols, rows, uavs, D (m)
    ("scale306", 17, 18, 6, 9000.0),
    ("scale729", 27, 27, 12, 12000.0),
    ("scale1024", 32, 32, 15, 14000.0),
]


def generate(name, cols, rows, m, d_max, seed):
    rnd = random.Random(seed)
    s = 130.0
    ph = [rnd.uniform(0, 2 * math.pi) for _ in range(4)]

    def z(x, y):
        return (150 + 40 * math.sin(x / 400 + ph[0]) * math.cos(y / 300 + ph[1])
                + 25 * math.sin(x / 170 + ph[2] + y / 230) + 10 * math.cos(y / 90 + ph[3]))

    wps = [[c * s, r * s, z(c * s, r * s) + 150.0] for r in range(rows) for c in range(cols)]
    depot = [-100.0, -100.0, z(-100, -100)]
    pts = [depot] + wps
    data = [math.dist(a, b) for a in pts for b in pts]
    return {"name": name, "depot": depot, "waypoints": wps, "waypoint_ids": list(range(1, len(wps) + 1)),
            "fleet": {"uavs": m, "route_bound_m": d_max, "speed_mps": 10.0},
            "dist": {"size": len(pts), "data": data}}


def run_solve(exe, inst_path, objective, formulation, time_limit, out_json):
    t0 = time.time()
    with open(out_json, "w") as out, open(out_json + ".stderr", "w") as err:
        p = subprocess.Popen([exe, "solve", inst_path, "--objective", objective, "--formulation", formulation,
                              "--time-limit", str(time_limit)], stdout=out, stderr=err)
        _, status, ru = os.wait4(p.pid, 0)
    wall = time.time() - t0
    rss_mb = ru.ru_maxrss / 1024.0
    r = json.load(open(out_json)) if os.waitstatus_to_exitcode(status) == 0 else {}
    return wall, rss_mb, r


def main():
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--time-limit", type=float, default=60.0)
    ap.add_argument("--exe", default=os.path.join(os.environ.get("CARGO_TARGET_DIR", "/var/cache/terraplan/target"),
                                                  "debug", "terraplan"))
    ap.add_argument("--out", default="results/bench/scale.csv")
    ap.add_argument("--no-pyvrp", action="store_true")
    a = ap.parse_args()
    work = os.path.splitext(a.out)[0]
    os.makedirs(work, exist_ok=True)
    rows = []
    for k, (name, cols, rws, m, d_max) in enumerate(SCENES):
        inst = generate(name, cols, rws, m, d_max, seed=k + 1)
        path = os.path.join(work, name + ".instance.json")
        with open(path, "w") as f:
            json.dump(inst, f)
        pyvrp_total = None
        if not a.no_pyvrp:
            sys.path.insert(0, HERE)
            from pyvrp_compare import solve as pyvrp_solve
            ok, total, _, _ = pyvrp_solve(inst, a.time_limit, 0)
            pyvrp_total = total if ok else None
        for objective, formulation in [("minsum", "two-commodity"), ("minmax", "bisection")]:
            out_json = os.path.join(work, f"{name}_{objective}.json")
            wall, rss, r = run_solve(a.exe, path, objective, formulation, a.time_limit, out_json)
            obj = r.get("objective_value")
            ref = pyvrp_total if objective == "minsum" else None
            row = {
                "instance": name, "n": len(inst["waypoints"]), "m": m, "route_bound_m": d_max,
                "objective": objective, "formulation": formulation, "time_limit_s": a.time_limit,
                "wall_s": f"{wall:.1f}", "over_limit_s": f"{wall - a.time_limit:.1f}", "max_rss_mb": f"{rss:.0f}",
                "status": r.get("status", "error"), "objective_value": "" if obj is None else f"{obj:.1f}",
                "bound": "" if r.get("bound") is None else f"{r['bound']:.1f}",
                "bound_source": r.get("bound_source") or "",
                "gap": "" if r.get("gap") is None else f"{r['gap']:.4f}",
                "restricted_edges": r.get("restricted_edges") or "",
                "heuristic_objective": "" if r.get("heuristic_objective") is None else f"{r['heuristic_objective']:.1f}",
                "checked": str(r.get("checked", False)).lower(),
                "pyvrp_minsum_same_time": "" if ref is None else f"{ref:.1f}",
                "vs_pyvrp": "" if (ref is None or obj is None) else f"{obj / ref - 1:.4f}",
            }
            rows.append(row)
            print(", ".join(f"{k}={v}" for k, v in row.items()), flush=True)
    sys.path.insert(0, HERE)
    from pyvrp_compare import write_rows
    write_rows(a.out, rows)
    return 0


if __name__ == "__main__":
    sys.exit(main())
