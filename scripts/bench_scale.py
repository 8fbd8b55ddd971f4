#!/usr/bin/env python3
"""Routing at survey scale: n = 306, 729 and 1,024 waypoints, 6-15 UAVs, both objectives.

    python3 scripts/bench_scale.py [--time-limit 60] [--exe PATH] [--out results/bench/scale.csv]
                                   [--only scale729,scale1024] [--modes solve,heuristic]
                                   [--no-pyvrp] [--reuse-pyvrp] [--seed 0]

Generates three rugged-terrain grid instances deterministically (130 m cells at 150 m over three
superposed sine ridges of 40, 25 and 10 m, the depot 140 m off one corner; Instance JSON files in
<out stem>/) and, per instance and objective, runs as separate processes (wall time and max RSS
from os.wait4):

- mode `solve`: `terraplan solve` as a user would, min-sum two-commodity and min-max bisection,
  with `--time-limit T` for the whole solve (the heuristic start gets a quarter of it);
- mode `heuristic`: `terraplan solve --formulation heuristic` with the same T as its only budget
  (`heuristic_iterations` = 10^9, `heuristic_time_limit_s` = T): the routes at equal wall time.

PyVRP 0.14.1 (`pip install pyvrp`, the model of scripts/pyvrp_compare.py) gets the same T:
min-sum directly; min-max by bisection on `max_distance` (a quarter of T for a min-sum start,
then probes of T/8 between 0.9 x its total / m and its longest route, each feasible probe
lowering the upper end to its own longest route). PyVRP's results are saved beside the
instances (`<name>_pyvrp_<objective>_<T>s.json`) and `--reuse-pyvrp` reads them back instead of
re-running. One CSV row per terraplan run, with PyVRP's value at the same T and the ratio.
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


def run_solve(exe, inst_path, objective, formulation, time_limit, out_json, extra=()):
    t0 = time.time()
    with open(out_json, "w") as out, open(out_json + ".stderr", "w") as err:
        p = subprocess.Popen([exe, "solve", inst_path, "--objective", objective, "--formulation", formulation,
                              "--time-limit", str(time_limit), *extra], stdout=out, stderr=err)
        _, status, ru = os.wait4(p.pid, 0)
    wall = time.time() - t0
    rss_mb = ru.ru_maxrss / 1024.0
    r = json.load(open(out_json)) if os.waitstatus_to_exitcode(status) == 0 else {}
    return wall, rss_mb, r


PYVRP_SCALE = 1000  # metres -> millimetres, as in scripts/pyvrp_compare.py


def pyvrp_data(inst):
    """The PyVRP ProblemData of scripts/pyvrp_compare.py's model (distances rounded up to mm)."""
    from pyvrp_compare import build_model
    return build_model(inst).data()


def pyvrp_lengths(inst, best):
    """Route lengths in metres from the float matrix, and whether every waypoint is visited once."""
    size = inst["dist"]["size"]
    data = inst["dist"]["data"]
    lengths, seen = [], []
    for r in best.routes():
        nodes = [a.idx + 1 for a in r if a.is_client()]
        prev, length = 0, 0.0
        for v in nodes:
            length += data[prev * size + v]
            prev = v
        lengths.append(length + data[prev * size])
        seen += nodes
    return lengths, sorted(seen) == list(range(1, len(inst["waypoints"]) + 1))


def pyvrp_minmax(inst, time_limit, seed):
    """PyVRP's min-max by bisection on max_distance within `time_limit` (see the module doc).
    Returns (longest route in metres or None, probes as (max_distance_m, feasible, longest_m))."""
    import pyvrp
    from pyvrp.stop import MaxRuntime
    t0 = time.time()
    data = pyvrp_data(inst)
    vt = data.vehicle_type(0)
    d_max = inst["fleet"]["route_bound_m"]
    m = inst["fleet"]["uavs"]

    def probe(bound_m, secs):
        dd = data.replace(vehicle_types=[vt.replace(max_distance=int(bound_m * PYVRP_SCALE))])
        res = pyvrp.solve(dd, stop=MaxRuntime(max(secs, 0.1)), seed=seed, display=False)
        lengths, complete = pyvrp_lengths(inst, res.best)
        ok = res.best.is_feasible() and complete and max(lengths) <= min(bound_m, d_max) * (1 + 1e-6)
        return ok, max(lengths), sum(lengths)

    ok, hi, total = probe(d_max, time_limit / 4)
    probes = [(d_max, ok, hi)]
    if not ok:
        return None, probes
    lo = 0.9 * total / m
    while time.time() - t0 < time_limit - 0.5 and hi - lo > 1e-4 * hi:
        mid = 0.5 * (lo + hi)
        ok, longest, _ = probe(mid, min(time_limit / 8, time_limit - (time.time() - t0)))
        probes.append((mid, ok, longest))
        if ok:
            hi = min(hi, longest)
        else:
            lo = mid
    return hi, probes


def pyvrp_reference(inst, objective, time_limit, seed, cache, reuse):
    """PyVRP's objective at `time_limit` (min-sum or min-max), cached in `cache`."""
    if reuse and os.path.exists(cache):
        return json.load(open(cache)).get("value")
    t0 = time.time()
    if objective == "minsum":
        sys.path.insert(0, HERE)
        from pyvrp_compare import solve as pyvrp_solve
        ok, total, _, _ = pyvrp_solve(inst, time_limit, seed)
        value, extra = (total if ok else None), {}
    else:
        value, probes = pyvrp_minmax(inst, time_limit, seed)
        extra = {"probes": probes}
    json.dump({"objective": objective, "time_limit_s": time_limit, "seed": seed, "value": value,
               "seconds": time.time() - t0, **extra}, open(cache, "w"))
    return value


def main():
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--time-limit", type=float, default=60.0)
    ap.add_argument("--exe", default=os.path.join(os.environ.get("CARGO_TARGET_DIR", "/var/cache/terraplan/target"),
                                                  "debug", "terraplan"))
    ap.add_argument("--out", default="results/bench/scale.csv")
    ap.add_argument("--only", default="", help="comma-separated instance names (default: all three)")
    ap.add_argument("--modes", default="solve,heuristic", help="solve, heuristic or both (comma-separated)")
    ap.add_argument("--seed", type=int, default=0, help="PyVRP's seed (terraplan's is its default, 0)")
    ap.add_argument("--no-pyvrp", action="store_true")
    ap.add_argument("--reuse-pyvrp", action="store_true", help="read PyVRP's saved results when present")
    a = ap.parse_args()
    work = os.path.splitext(a.out)[0]
    os.makedirs(work, exist_ok=True)
    only = set(filter(None, a.only.split(",")))
    modes = [m for m in a.modes.split(",") if m]
    assert all(m in ("solve", "heuristic") for m in modes), modes
    t = a.time_limit
    rows = []
    for k, (name, cols, rws, m, d_max) in enumerate(SCENES):
        if only and name not in only:
            continue
        inst = generate(name, cols, rws, m, d_max, seed=k + 1)
        path = os.path.join(work, name + ".instance.json")
        with open(path, "w") as f:
            json.dump(inst, f)
        for objective, formulation in [("minsum", "two-commodity"), ("minmax", "bisection")]:
            ref = None
            if not a.no_pyvrp:
                cache = os.path.join(work, f"{name}_pyvrp_{objective}_{t:g}s.json")
                ref = pyvrp_reference(inst, objective, t, a.seed, cache, a.reuse_pyvrp)
            for mode in modes:
                out_json = os.path.join(work, f"{name}_{objective}" + ("_heuristic" if mode == "heuristic" else "") + ".json")
                if mode == "solve":
                    form, extra = formulation, ()
                else:
                    form, extra = "heuristic", ("--set", "heuristic_iterations=1000000000",
                                                "--set", f"heuristic_time_limit_s={t}")
                wall, rss, r = run_solve(a.exe, path, objective, form, t, out_json, extra)
                obj = r.get("objective_value")
                row = {
                    "instance": name, "n": len(inst["waypoints"]), "m": m, "route_bound_m": d_max,
                    "objective": objective, "formulation": form, "time_limit_s": t,
                    "wall_s": f"{wall:.1f}", "over_limit_s": f"{wall - t:.1f}", "max_rss_mb": f"{rss:.0f}",
                    "status": r.get("status", "error"), "objective_value": "" if obj is None else f"{obj:.1f}",
                    "bound": "" if r.get("bound") is None else f"{r['bound']:.1f}",
                    "bound_source": r.get("bound_source") or "",
                    "gap": "" if r.get("gap") is None else f"{r['gap']:.4f}",
                    "restricted_edges": r.get("restricted_edges") or "",
                    "heuristic_objective": "" if r.get("heuristic_objective") is None else f"{r['heuristic_objective']:.1f}",
                    "heuristic_iterations": r.get("heuristic_iterations") or "",
                    "heuristic_seconds": "" if r.get("heuristic_seconds") is None else f"{r['heuristic_seconds']:.1f}",
                    "heuristic_work": r.get("heuristic_work") or "",
                    "heuristic_stopped_by": ("clock" if r.get("heuristic_stopped_by_clock")
                                             else "work" if r.get("heuristic_stopped_by_work") else "iterations"),
                    "checked": str(r.get("checked", False)).lower(),
                    "pyvrp_same_time": "" if ref is None else f"{ref:.1f}",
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
