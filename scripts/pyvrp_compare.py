#!/usr/bin/env python3
"""Min-sum reference solutions from PyVRP for terraplan routing instances.

Optional tooling, not a dependency: `pip install pyvrp` (tested with 0.14.1).

    python3 scripts/pyvrp_compare.py results/bench/routing/*.instance.json \
        --time-limit 30 --seed 0 --out results/bench/routing_pyvrp.csv

Each instance (terraplan's Instance JSON: depot, waypoints, fleet, dist) becomes a PyVRP model
with the depot, one client per waypoint, `fleet.uavs` vehicles with `max_distance = D`, and the
instance's own distance matrix (scaled to integer millimetres, as PyVRP needs integers; lengths
are recomputed from the float matrix afterwards). One CSV row per instance: instance, waypoints,
uavs, objective (minsum), solver (pyvrp), seed, time_limit_s, feasible, objective_value (metres,
from the float matrix), routes, seconds.
"""

import argparse
import csv
import json
import os
import sys
import time

SCALE = 1000  # metres -> millimetres


def build_model(inst):
    """The PyVRP model of `inst`: its float distances in mm, rounded up (an accepted route is within D
    in metres too), and max_distance = D in mm, rounded down (never looser than D)."""
    from pyvrp import Model

    n = len(inst["waypoints"])
    size = inst["dist"]["size"]
    data = inst["dist"]["data"]
    fleet = inst["fleet"]
    m = Model()
    locs = [m.add_location(x=inst["depot"][0], y=inst["depot"][1], name="depot")]
    locs += [m.add_location(x=w[0], y=w[1], name=f"wp{k + 1}") for k, w in enumerate(inst["waypoints"])]
    depot = m.add_depot(locs[0])
    for k in range(1, n + 1):
        m.add_client(locs[k])
    m.add_vehicle_type(
        num_available=fleet["uavs"],
        max_distance=int(fleet["route_bound_m"] * SCALE),
        start_depot=depot,
        end_depot=depot,
    )
    for i in range(n + 1):
        for j in range(n + 1):
            if i != j:
                dij = int(-(-data[i * size + j] * SCALE // 1))
                m.add_edge(locs[i], locs[j], distance=dij, duration=dij)
    return m


def solve(inst, time_limit, seed):
    from pyvrp.stop import MaxRuntime

    n = len(inst["waypoints"])
    size = inst["dist"]["size"]
    data = inst["dist"]["data"]
    d = lambda i, j: data[i * size + j]
    fleet = inst["fleet"]
    m = build_model(inst)
    t0 = time.time()
    res = m.solve(stop=MaxRuntime(time_limit), seed=seed, display=False)
    secs = time.time() - t0
    routes = []
    total = 0.0
    # a route iterates over activities; a client activity's idx is the client's index (0-based),
    # i.e. terraplan node idx + 1 (checked below against PyVRP's own route distance)
    for r in res.best.routes():
        nodes = [a.idx + 1 for a in r if a.is_client()]
        length = 0.0
        prev = 0
        for v in nodes:
            length += d(prev, v)
            prev = v
        length += d(prev, 0)
        assert abs(length * SCALE - r.distance()) <= len(nodes) + 2, (length, r.distance())
        total += length
        routes.append({"nodes": nodes, "length_m": length})
    ok = res.best.is_feasible() and all(r["length_m"] <= fleet["route_bound_m"] * (1 + 1e-6) for r in routes)
    visited = sorted(v for r in routes for v in r["nodes"])
    ok = ok and visited == list(range(1, n + 1))
    return ok, total, routes, secs


def main():
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("instances", nargs="+")
    ap.add_argument("--time-limit", type=float, default=30.0)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--out", default="results/bench/routing_pyvrp.csv")
    a = ap.parse_args()
    rows = []
    for path in a.instances:
        with open(path) as f:
            inst = json.load(f)
        ok, total, routes, secs = solve(inst, a.time_limit, a.seed)
        rows.append(
            {
                "instance": inst["name"],
                "waypoints": len(inst["waypoints"]),
                "uavs": inst["fleet"]["uavs"],
                "objective": "minsum",
                "solver": "pyvrp",
                "seed": a.seed,
                "time_limit_s": a.time_limit,
                "feasible": str(ok).lower(),
                "objective_value": f"{total:.6f}",
                "routes": " | ".join(" ".join(map(str, r["nodes"])) for r in routes),
                "seconds": f"{secs:.3f}",
            }
        )
        print(f"{inst['name']}: feasible={ok} total={total:.3f} m routes={[round(r['length_m'], 1) for r in routes]} {secs:.1f}s")
    write_rows(a.out, rows)
    return 0


def write_rows(path, rows):
    """Writes dict rows as CSV (the first row's keys as header) through a temporary file."""
    os.makedirs(os.path.dirname(path) or ".", exist_ok=True)
    tmp = path + ".tmp"
    with open(tmp, "w", newline="") as f:
        w = csv.DictWriter(f, fieldnames=list(rows[0].keys()))
        w.writeheader()
        w.writerows(rows)
    os.replace(tmp, path)


if __name__ == "__main__":
    sys.exit(main())
