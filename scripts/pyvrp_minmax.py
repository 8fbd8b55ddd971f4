#!/usr/bin/env python3
"""Min-max reference values from PyVRP for terraplan routing instances (issue 15's incumbent target).

Optional tooling, not a dependency: `pip install pyvrp` (tested with 0.14.1).

    python3 scripts/pyvrp_minmax.py results/*/instance_normal.json --time-limit 120 \
        --out results/bench/minmax_pyvrp.csv [--append]

For each instance, PyVRP's min-max by bisection on `max_distance` within the time limit (the same
search as scripts/bench_scale.py's `pyvrp_minmax`: a min-sum solve with D for a quarter of the time,
then probes of an eighth each), one process at a time, seed 0. One CSV row per instance: instance
(`<run>-<view>`, the name of results/bench/minmax.csv), waypoints, uavs, time_limit_s, seconds,
longest (metres, recomputed from the instance's float matrix; empty when PyVRP found no route set
within D), probes, feasible_probes, pyvrp (version). The probes are in the JSON beside the CSV
(`<out stem>/<instance>_<T>s.json`; `--reuse` reads them back instead of solving).
"""

import argparse
import csv
import json
import os
import sys
import time

HERE = os.path.dirname(os.path.abspath(__file__))
sys.path.insert(0, HERE)
from bench_scale import pyvrp_minmax  # noqa: E402  (the bisection on max_distance)
from pyvrp_compare import write_rows  # noqa: E402  (atomic CSV writer shared by the bench scripts)


def name_of(path):
    """`results/san_diego/instance_normal.json` -> `san_diego-normal` (else the file's stem)."""
    base = os.path.basename(path)
    run = os.path.basename(os.path.dirname(os.path.abspath(path)))
    if base.startswith("instance_") and base.endswith(".json"):
        return f"{run}-{base[len('instance_'):-len('.json')]}"
    return os.path.splitext(base)[0]


def main():
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("instances", nargs="+")
    ap.add_argument("--time-limit", type=float, default=120.0)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--out", default="results/bench/minmax_pyvrp.csv")
    ap.add_argument("--append", action="store_true", help="keep the CSV's rows of other instances and time limits")
    ap.add_argument("--reuse", action="store_true", help="read back the probe JSONs of earlier runs (same T) instead of solving")
    a = ap.parse_args()
    from importlib.metadata import version

    pyvrp_version = version("pyvrp")

    stem = os.path.splitext(a.out)[0]
    os.makedirs(stem, exist_ok=True)
    rows = []
    if a.append and os.path.exists(a.out):
        rows = list(csv.DictReader(open(a.out)))
    for path in a.instances:
        inst = json.load(open(path))
        name = name_of(path)
        cache = os.path.join(stem, f"{name}_{int(a.time_limit)}s.json")
        if a.reuse and os.path.exists(cache):
            c = json.load(open(cache))
            longest, probes, secs = c["longest"], c["probes"], c["seconds"]
        else:
            t0 = time.time()
            longest, probes = pyvrp_minmax(inst, a.time_limit, a.seed)
            secs = time.time() - t0
            with open(cache + ".tmp", "w") as f:
                json.dump({"instance": name, "time_limit_s": a.time_limit, "seed": a.seed, "longest": longest,
                           "seconds": secs, "probes": probes, "pyvrp": pyvrp_version}, f)
            os.replace(cache + ".tmp", cache)
        row = {"instance": name, "waypoints": len(inst["waypoints"]), "uavs": inst["fleet"]["uavs"],
               "time_limit_s": a.time_limit, "seconds": round(secs, 1),
               "longest": "" if longest is None else longest, "probes": len(probes),
               "feasible_probes": sum(1 for p in probes if p[1]), "pyvrp": pyvrp_version}
        rows = [r for r in rows if not (r["instance"] == name and float(r["time_limit_s"]) == a.time_limit)]
        rows.append(row)
        print(f"{name}: {longest} ({secs:.0f} s, {len(probes)} probes)", flush=True)
        write_rows(a.out, rows)
    return 0


if __name__ == "__main__":
    sys.exit(main())
