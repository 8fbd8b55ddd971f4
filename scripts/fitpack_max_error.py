#!/usr/bin/env python3
"""FITPACK at terraplan's guarantee: the smoothest fit whose max error is within E (optional tooling).

`fitpack_compare.py` sets FITPACK beside terraplan at equal RMSE, where FITPACK's max error is 1.1–3 × E
on the real scenes. This script asks the other question, the one terraplan's fit answers: what does a
FITPACK fit cost (coefficients, wall time) when every data point must be within E? For every real
scene (the grids `bench_fit_real` dumped into results/bench/grids/) and every E of the real bench, it
searches the smoothing factor s of scipy's RectBivariateSpline (bicubic, FITPACK regrid) by bisection
on log s for the largest s whose max |z − S| over the grid is ≤ E (FITPACK's max error is not
monotone in s, so the result is the largest such s among those tried, not provably the largest),
then times that fit alone and reports how long the search took in all.

Terraplan's side: control points and max error from results/bench/fit_real.csv (the default method),
and its fit time (the time `terraplan fit` reports) measured here, alternately with FITPACK's fit at
the s found, REPEATS rounds, medians (this machine's speed drifts, so both are timed in the same rounds).

Writes results/bench/fit_real_maxerr.csv.

Usage:  python3 scripts/fitpack_max_error.py [TERRAPLAN_BINARY] [--steps N] [--rounds N]
Needs:  pip install scipy numpy; the grids from `cargo test --test bench -- --ignored bench_fit_real`
"""

import csv
import json
import os
import statistics
import sys
import time
import warnings
from pathlib import Path

import numpy as np
import scipy
from scipy.interpolate import RectBivariateSpline

sys.path.insert(0, str(Path(__file__).resolve().parent))
from fit_timing_interleaved import fit_input, terraplan_fit  # noqa: E402

GRIDS = Path("results/bench/grids")
FIT_REAL = Path("results/bench/fit_real.csv")
TIMING = Path("results/bench/fit_real_timing.csv")
OUT = Path("results/bench/fit_real_maxerr.csv")
SCENES = ["autzen_dtm", "autzen_1m", "point_loma_srtm"]
TOLERANCES = [0.5, 1.0, 2.0, 5.0]
REPEATS = 7
COLUMNS = [
    "scene", "points", "tolerance_m",
    "terraplan_control_points", "terraplan_max_error", "terraplan_fit_s",
    "fitpack_s", "fitpack_coefficients", "fitpack_max_error", "fitpack_rmse", "fitpack_fit_s",
    "fitpack_search_fits", "fitpack_search_s", "coefficient_ratio", "time_ratio_single_fit",
    "time_ratio_search", "share_of_rounds_terraplan_faster", "scipy",
]


def load(scene):
    h = json.loads((GRIDS / f"{scene}.json").read_text())
    z = np.fromfile(GRIDS / f"{scene}.bin", dtype="<f8").reshape(h["ny"], h["nx"])
    x = h["x0"] + h["dx"] * np.arange(h["nx"])
    y = h["y0"] + h["dy"] * np.arange(h["ny"])
    # filled nodes are fitted but are not data: the max error and RMSE are over the data points
    global KNOWN
    KNOWN = np.ones(z.shape, dtype=bool)
    if h.get("known"):
        KNOWN = np.fromfile(GRIDS / f"{scene}_known.bin", dtype=np.uint8).reshape(h["ny"], h["nx"]) == 1
    return h, x, y, z


KNOWN = None


def fit(x, y, z, s):
    """One FITPACK fit: (seconds, coefficients, max error, RMSE)."""
    t = time.perf_counter()
    try:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            f = RectBivariateSpline(y, x, z, s=s)
    except ValueError:
        # FITPACK's ier = 3 ("s too small", its iteration limit): no fit at this s; the search
        # treats it as not within E and looks at larger s.
        return time.perf_counter() - t, 0, float("inf"), float("inf")
    secs = time.perf_counter() - t
    r = (f(y, x) - z)[KNOWN]
    tx, ty = f.get_knots()
    return secs, (len(tx) - 4) * (len(ty) - 4), float(np.abs(r).max()), float(np.sqrt(np.mean(r * r)))


def search(x, y, z, tol, steps):
    """The largest s tried whose fit is within tol, by bisection on log s; (s, fits, seconds)."""
    m = z.size
    t0 = time.perf_counter()
    fits = 0
    hi = np.log(m * tol * tol)  # RMSE ≈ tol: the max error is above tol there
    lo = hi
    best = None
    # Down by factors of 10 until a fit is within tol (or s is tiny: interpolation is within any tol).
    while True:
        lo -= np.log(10.0)
        fits += 1
        if fit(x, y, z, float(np.exp(lo)))[2] <= tol:
            best = lo
            break
        hi = lo
        if lo < np.log(1e-6 * m):
            return 0.0, fits, time.perf_counter() - t0
    for _ in range(steps):
        mid = 0.5 * (best + hi)
        fits += 1
        if fit(x, y, z, float(np.exp(mid)))[2] <= tol:
            best = mid
        else:
            hi = mid
    return float(np.exp(best)), fits, time.perf_counter() - t0


def terraplan_rows():
    ours = {}
    with FIT_REAL.open() as f:
        for r in csv.DictReader(f):
            if r["method"].startswith("terraplan E=") and "paper" not in r["method"]:
                ours[(r["scene"], float(r["tolerance_m"]))] = r
    return ours


def main():
    args = sys.argv[1:]
    opts = {"--steps": 10, "--rounds": REPEATS}
    for k in opts:
        if k in args:
            i = args.index(k)
            opts[k] = int(args[i + 1])
            del args[i : i + 2]
    target = os.environ.get("CARGO_TARGET_DIR", "target")
    binary = args[0] if args else f"{target}/debug/terraplan"
    ours = terraplan_rows()
    med = statistics.median
    rows = []
    for scene in SCENES:
        if not (GRIDS / f"{scene}.json").exists():
            sys.exit(f"{GRIDS / scene}.json is missing: run `cargo test --test bench -- --ignored bench_fit_real` first")
        h, x, y, z = load(scene)
        asc = fit_input(scene, h, z)
        for tol in TOLERANCES:
            s, nfits, search_s = search(x, y, z, tol, opts["--steps"])
            theirs, mine = [], []
            for r in range(opts["--rounds"]):
                for who in (["t", "f"] if r % 2 == 0 else ["f", "t"]):
                    if who == "t":
                        mine.append(terraplan_fit(binary, asc, tol)[0])
                    else:
                        run = fit(x, y, z, s)
                        theirs.append(run[0])
            _, coef, maxe, rmse = run
            o = ours.get((scene, tol))
            ncp = int(o["control_points"]) if o else None
            t, secs = med(mine), med(theirs)
            row = {
                "scene": scene, "points": int(KNOWN.sum()), "tolerance_m": tol,
                "terraplan_control_points": ncp if ncp is not None else "",
                "terraplan_max_error": o["max_error"] if o else "",
                "terraplan_fit_s": f"{t:.4f}",
                "fitpack_s": f"{s:.6g}", "fitpack_coefficients": coef,
                "fitpack_max_error": f"{maxe:.4f}", "fitpack_rmse": f"{rmse:.4f}",
                "fitpack_fit_s": f"{secs:.4f}", "fitpack_search_fits": nfits,
                "fitpack_search_s": f"{search_s:.3f}",
                "coefficient_ratio": f"{ncp / coef:.3f}" if ncp else "",
                "time_ratio_single_fit": f"{t / secs:.2f}",
                "time_ratio_search": f"{t / search_s:.3f}",
                "share_of_rounds_terraplan_faster": f"{sum(a < b for a, b in zip(mine, theirs)) / len(mine):.2f}",
                "scipy": scipy.__version__,
            }
            print(",".join(str(row[c]) for c in COLUMNS), flush=True)
            rows.append(row)
    tmp = OUT.with_suffix(".csv.tmp")
    with tmp.open("w", newline="") as f:
        w = csv.DictWriter(f, fieldnames=COLUMNS)
        w.writeheader()
        w.writerows(rows)
    tmp.replace(OUT)
    print(f"wrote {OUT}")


if __name__ == "__main__":
    main()
