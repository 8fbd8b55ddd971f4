#!/usr/bin/env python3
"""FITPACK baseline for the NURBS fit benchmark (optional tooling, not a dependency).

Reads the grids that `terraplan::nurbs::bench::run` dumped into results/bench/grids/ (raw little-endian
f64 heights, row-major with x fastest, plus a JSON header), fits scipy's RectBivariateSpline (FITPACK
regrid, bicubic) with smoothing s = k * m * sigma^2 for a few k (k = 1 is the standard choice; 0.8, 0.9 and
0.95 give FITPACK's more accurate, costlier fits, so that accurate terraplan fits have a bracket), and
writes its rows into results/bench/fit.csv with the same columns, replacing earlier FITPACK rows and
keeping terraplan's. Timing covers the spline construction (the fit) only, median (and minimum, `seconds_min`) of 7 runs.

Then it compares the two side by side and writes results/bench/fit_compare.csv: for every terraplan
row, FITPACK's coefficient count at the same RMSE against the noise-free surface (log-log interpolation
between the FITPACK rows that bracket it on FITPACK's Pareto front of coefficients against RMSE;
"extrapolated" when none do), the ratio, and the wall times
of terraplan and of the bracketing FITPACK fits (median and fastest of 7 each).

Real scenes (results/bench/fit_real.csv, no noise-free surface): s = m·(f·r)² for f in REAL_FACTORS
around every RMSE r of terraplan's rows, and the comparison is on the RMSE against the data; the
compare file is then fit_real_compare.csv, with FITPACK's max error beside its coefficient count.

Usage:  python3 scripts/fitpack_compare.py [results/bench/fit.csv]            # fit, then compare
        python3 scripts/fitpack_compare.py results/bench/fit_real.csv
        python3 scripts/fitpack_compare.py --compare-only [results/bench/fit.csv]
Needs:  pip install scipy numpy
"""

import csv
import json
import sys
import time
from pathlib import Path

import numpy as np
import scipy
from scipy.interpolate import RectBivariateSpline

COLUMNS = [
    "scene", "points", "method", "seconds", "control_points", "rmse_data", "rmse_truth", "max_error",
    "tolerance_m", "max_error_truth", "mse_inversion", "inversion_seconds", "unmet_points", "notes",
    "seconds_min",
]
FACTORS = [0.8, 0.9, 0.95, 1.0, 1.1, 1.25, 1.5, 2.0, 4.0, 8.0]
# Real scenes: FITPACK's target RMSE as these multiples of each terraplan RMSE.
REAL_FACTORS = [0.8, 0.9, 1.0, 1.1, 1.25]
REPEATS = 7


def load(grid_dir: Path, scene: str):
    h = json.loads((grid_dir / f"{scene}.json").read_text())
    nx, ny = h["nx"], h["ny"]
    z = np.fromfile(grid_dir / f"{scene}.bin", dtype="<f8").reshape(ny, nx)
    truth = None
    if h.get("truth"):
        truth = np.fromfile(grid_dir / f"{scene}_truth.bin", dtype="<f8").reshape(ny, nx)
    # Filled nodes (voids the reader filled) are fitted, as terraplan fits them, but are not data:
    # errors and RMSE are taken over the data points only, as in terraplan's report.
    known = np.ones((ny, nx), dtype=bool)
    if h.get("known"):
        known = np.fromfile(grid_dir / f"{scene}_known.bin", dtype=np.uint8).reshape(ny, nx) == 1
    h["known_mask"] = known
    x = h["x0"] + h["dx"] * np.arange(nx)
    y = h["y0"] + h["dy"] * np.arange(ny)
    return h, x, y, z, truth


def smoothings(h, z, truth, ours):
    """(label, s) pairs: k·m·σ² for the synthetic scenes (noise σ known); for a real scene (no
    truth), s = m·(f·r)² around every RMSE r of terraplan's rows, so that FITPACK's RMSE brackets it."""
    m = z.size
    if truth is not None:
        return [(f"s={k:g}*m*sigma^2", k * m * h["sigma_m"] ** 2) for k in FACTORS]
    rs = sorted({float(r["rmse_data"]) for r in ours if r["scene"] == h["scene"]})
    ss = sorted({round(m * (f * r) ** 2, 3) for r in rs for f in REAL_FACTORS})
    return [(f"s={s:g}", s) for s in ss if s > 0]


def fit_rows(h, x, y, z, truth, ours):
    rows = []
    m = z.size
    for label, s in smoothings(h, z, truth, ours):
        # RectBivariateSpline wants z[i, j] at (x[i], y[j]); our grid is z[j, i]. Median of REPEATS
        # runs, as on the Rust side (the machine is shared).
        zt = np.ascontiguousarray(z.T)
        times = []
        try:
            for _ in range(REPEATS):
                t0 = time.perf_counter()
                spl = RectBivariateSpline(x, y, zt, kx=3, ky=3, s=s)
                times.append(time.perf_counter() - t0)
        except ValueError as e:
            # FITPACK cannot reach fp = s (s too small for its iteration limit): no row.
            print(f"{h['scene']:8} {label:<18} skipped: {str(e).strip().splitlines()[0]}", flush=True)
            continue
        secs = sorted(times)[len(times) // 2]
        fastest = min(times)
        fit = spl(x, y).T  # back to [j, i]
        err = (fit - z)[h["known_mask"]]
        tx, ty = spl.get_knots()
        ncoef = len(spl.get_coeffs())
        row = {
            "scene": h["scene"],
            "points": int(h["known_mask"].sum()),
            "method": f"fitpack {label}",
            "seconds": f"{secs:.4f}",
            "control_points": ncoef,
            "rmse_data": f"{np.sqrt(np.mean(err**2)):.6f}",
            "rmse_truth": "",
            "max_error": f"{np.max(np.abs(err)):.6f}",
            "tolerance_m": "",
            "max_error_truth": "",
            "mse_inversion": "",
            "inversion_seconds": "",
            "unmet_points": "",
            "seconds_min": f"{fastest:.4f}",
            "notes": f"scipy {scipy.__version__} RectBivariateSpline kx=ky=3; knots {len(tx)}x{len(ty)}; "
            f"coefficients {len(tx) - 4}x{len(ty) - 4}; residual {spl.get_residual():.1f}",
        }
        if truth is not None:
            d = fit - truth
            row["rmse_truth"] = f"{np.sqrt(np.mean(d**2)):.6f}"
            row["max_error_truth"] = f"{np.max(np.abs(d)):.6f}"
        print(f"{h['scene']:8} {label:<18} {secs:8.3f} s  coef {ncoef:7d}  rmse_data {row['rmse_data']}  "
              f"rmse_truth {row['rmse_truth']}  max {row['max_error']}", flush=True)
        rows.append(row)
    return rows


def compare(out: Path):
    """Writes <out stem>_compare.csv beside `out` and prints it (see the module docs). Accuracy is the
    RMSE against the noise-free surface where the scene has one, else against the data."""
    import math

    with out.open() as f:
        rows = list(csv.DictReader(f))
    lines = []
    header = ("scene,points,tolerance_m,method,control_points,rmse,rmse_against,max_error,seconds,seconds_min,"
              "fitpack_control_points_at_equal_rmse,fitpack_max_error,fitpack_seconds,fitpack_seconds_min,ratio,"
              "fitpack_bracket,note")
    for scene in sorted({r["scene"] for r in rows}):
        here = [r for r in rows if r["scene"] == scene]
        key = "rmse_truth" if all(r["rmse_truth"] for r in here) else "rmse_data"
        fp = sorted(
            ((float(r[key]), float(r["control_points"]), float(r["seconds"]), float(r["seconds_min"] or "nan"),
              r["method"], float(r["max_error"])) for r in here if r["method"].startswith("fitpack")),
        )
        # FITPACK's Pareto front: drop fits that another fit beats on both counts (with s < m·σ² it
        # starts fitting the noise: more coefficients and a worse RMSE against the truth).
        fp = [f for f in fp if not any(g[0] <= f[0] and g[1] < f[1] for g in fp)]
        if len(fp) < 2:
            continue
        for r in here:
            if not r["method"].startswith("terraplan"):
                continue
            e, c = float(r[key]), int(r["control_points"])
            # The FITPACK pair bracketing e (by RMSE), or the nearest pair when e is outside.
            i = next((k for k in range(len(fp) - 1) if fp[k][0] <= e <= fp[k + 1][0]), None)
            note = ""
            if i is None and e < fp[0][0]:
                # More accurate than any FITPACK fit: compare with its most accurate one, which bounds
                # FITPACK's count from below (the ratio is then an upper bound).
                i, note = 0, "more accurate than every FITPACK fit: ratio against its most accurate one (upper bound)"
            elif i is None:
                i, note = len(fp) - 2, "extrapolated beyond FITPACK's least accurate fit"
            (e0, c0, s0, m0, n0, x0), (e1, c1, s1, m1, n1, x1) = fp[i], fp[i + 1]
            if e < e0 or e1 <= e0:
                # (e1 = e0: FITPACK fits of equal RMSE, as the single bicubic patch at every large s)
                cf = c0 if e < e0 else min(c0, c1)
            else:
                t = (math.log(e) - math.log(e0)) / (math.log(e1) - math.log(e0))
                cf = math.exp(math.log(c0) + t * (math.log(c1) - math.log(c0)))
            against = "truth" if key == "rmse_truth" else "data"
            lines.append(
                f"{scene},{r['points']},{r['tolerance_m']},{r['method']},{c},{e:.6f},{against},{r['max_error']},"
                f"{r['seconds']},{r['seconds_min']},{cf:.0f},{x0:.3f}/{x1:.3f},{s0:.4f}/{s1:.4f},{m0:.4f}/{m1:.4f},"
                f"{c / cf:.3f},{n0.split()[1]}/{n1.split()[1]},{note}"
            )
    dst = out.with_name(f"{out.stem}_compare.csv")
    tmp = dst.with_suffix(".csv.tmp")
    tmp.write_text(header + "\n" + "\n".join(lines) + "\n")
    tmp.replace(dst)
    print(header)
    print("\n".join(lines))
    print(f"wrote {dst}")


def main():
    args = [a for a in sys.argv[1:] if a != "--compare-only"]
    out = Path(args[0] if args else "results/bench/fit.csv")
    if "--compare-only" in sys.argv[1:]:
        compare(out)
        return
    grid_dir = out.parent / "grids"
    scenes = sorted(p.stem for p in grid_dir.glob("*.json"))
    if not scenes:
        sys.exit(f"no grids in {grid_dir}: run the bench first (cargo test --test bench -- --ignored)")
    kept = []
    if out.exists():
        with out.open() as f:
            kept = [r for r in csv.DictReader(f) if not r["method"].startswith("fitpack")]
    rows = []
    for scene in scenes:
        if not any(r["scene"] == scene for r in kept):
            continue  # a grid of the other bench (fit.csv and fit_real.csv share grids/)
        rows += fit_rows(*load(grid_dir, scene), kept)
    tmp = out.with_suffix(".csv.tmp")
    with tmp.open("w", newline="") as f:
        w = csv.DictWriter(f, fieldnames=COLUMNS, lineterminator="\n")
        w.writeheader()
        for r in kept + rows:
            w.writerow({c: r.get(c, "") for c in COLUMNS})
    tmp.replace(out)
    print(f"wrote {out}")
    compare(out)


if __name__ == "__main__":
    main()
