#!/usr/bin/env python3
"""Interleaved wall-time comparison of terraplan's fit and FITPACK (optional tooling, not a dependency).

This machine's speed drifts by a factor of up to two over minutes, so timing one method's runs and then
the other's can compare two different machines. This script alternates them: in every round it runs
FITPACK (scipy RectBivariateSpline, s = k·m·σ²) and `terraplan fit` on the very same grid, in
alternating order, and keeps both times. terraplan's time is the fit time its report prints
(Algorithm 3, knot placement and the guarantee; not the process start, the file read or the report's
point inversion). The grids are the ones `terraplan bench fit` dumped into results/bench/grids/, written
once as ESRI ASCII grids (full precision, so the heights are bit-identical).

Writes results/bench/fit_timing.csv: scene, method, rounds, median and fastest seconds, control points,
and for FITPACK rows the share of rounds in which terraplan was faster.

With --real, the cases are the default-method rows of results/bench/fit_real_compare.csv (the real
scenes, issue 17), each timed against the two FITPACK fits that bracket its RMSE there (s as in that
file's fitpack_bracket column); writes results/bench/fit_real_timing.csv.

With --against OLD_BINARY (and --real), an older terraplan binary is timed in the same rounds too
(order rotated every round) and the rows go to results/bench/fit_real_timing_ab.csv instead, with
the share of rounds in which the new binary was faster than the old one and than each FITPACK fit.

Usage:  python3 scripts/fit_timing_interleaved.py [TERRAPLAN_BINARY] [--rounds N] [--real] [--against OLD]
Needs:  pip install scipy numpy; a built terraplan (default: $CARGO_TARGET_DIR/debug/terraplan)
"""

import json
import os
import re
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
from scipy.interpolate import RectBivariateSpline

GRIDS = Path("results/bench/grids")
OUT = Path("results/bench/fit_timing.csv")
# (scene, terraplan tolerance E, FITPACK factors k to time against)
CASES = [("desert", 1.0, [1.1, 1.25]), ("coastal", 1.0, [0.9, 1.0])]


def load(scene):
    h = json.loads((GRIDS / f"{scene}.json").read_text())
    z = np.fromfile(GRIDS / f"{scene}.bin", dtype="<f8").reshape(h["ny"], h["nx"])
    return h, z


def write_asc(h, z, path):
    """ESRI ASCII grid, node-registered (xllcenter), rows from north to south, repr precision."""
    if path.exists():
        return
    tmp = path.with_suffix(".asc.tmp")
    with tmp.open("w") as f:
        f.write(f"ncols {h['nx']}\nnrows {h['ny']}\nxllcenter {h['x0']!r}\nyllcenter {h['y0']!r}\n")
        f.write(f"cellsize {h['dx']!r}\n")
        for row in z[::-1]:
            f.write(" ".join(repr(float(v)) for v in row))
            f.write("\n")
    tmp.replace(path)


def fit_input(scene, h, z):
    """What `terraplan fit` reads for a scene: the real-data bench's config (`grids/SCENE.toml`, the
    source file with the bench's read options, so filled nodes stay marked as filled), else the
    grid as an ESRI ASCII file (every node data)."""
    cfg = GRIDS / f"{scene}.toml"
    if cfg.exists():
        return cfg
    asc = GRIDS / f"{scene}.asc"
    write_asc(h, z, asc)
    return asc


def terraplan_fit(binary, asc, tol):
    out = subprocess.run([binary, "fit", str(asc), "--tolerance", str(tol)], capture_output=True, text=True, check=True)
    text = out.stdout + out.stderr
    secs = float(re.search(r"time: fit ([0-9.]+) s", text).group(1))
    ctrl = int(re.search(r"control grid \d+ × \d+ = (\d+)", text).group(1))
    return secs, ctrl


def real_cases():
    """(scene, E, [s, s]) for every default-method row of fit_real_compare.csv."""
    import csv

    with (GRIDS.parent / "fit_real_compare.csv").open() as f:
        rows = list(csv.DictReader(f))
    out = []
    for r in rows:
        if r["method"].endswith("paper"):
            continue
        ss = [float(b.split("=")[1]) for b in r["fitpack_bracket"].split("/")]
        out.append((r["scene"], float(r["tolerance_m"]), ss))
    return out


def fitpack_fit(h, z, k, absolute=False):
    x = h["x0"] + h["dx"] * np.arange(h["nx"])
    y = h["y0"] + h["dy"] * np.arange(h["ny"])
    zt = np.ascontiguousarray(z.T)
    s = k if absolute else k * z.size * h["sigma_m"] ** 2
    t0 = time.perf_counter()
    spl = RectBivariateSpline(x, y, zt, kx=3, ky=3, s=s)
    secs = time.perf_counter() - t0
    return secs, len(spl.get_coeffs())


def main():
    args = sys.argv[1:]
    rounds = 11
    if "--rounds" in args:
        i = args.index("--rounds")
        rounds = int(args[i + 1])
        del args[i : i + 2]
    against = None
    if "--against" in args:
        i = args.index("--against")
        against = args[i + 1]
        del args[i : i + 2]
    real = "--real" in args
    args = [a for a in args if a != "--real"]
    cases = real_cases() if real else CASES
    out_path = OUT.with_name("fit_real_timing.csv") if real else OUT
    target = os.environ.get("CARGO_TARGET_DIR", "target")
    binary = args[0] if args else f"{target}/debug/terraplan"
    if against:
        return main_ab(binary, against, cases, rounds, real)
    rows = []
    for scene, tol, factors in cases:
        h, z = load(scene)
        asc = fit_input(scene, h, z)
        ours, theirs = [], {k: [] for k in factors}
        ctrl = {}
        for r in range(rounds):
            order = ["t"] + factors if r % 2 == 0 else factors + ["t"]
            for m in order:
                if m == "t":
                    s, ctrl["t"] = terraplan_fit(binary, asc, tol)
                    ours.append(s)
                else:
                    s, ctrl[m] = fitpack_fit(h, z, m, absolute=real)
                    theirs[m].append(s)
        med = lambda v: sorted(v)[len(v) // 2]
        rows.append(f"{scene},terraplan E={tol:g},{rounds},{med(ours):.4f},{min(ours):.4f},{ctrl['t']},")
        for k in factors:
            faster = sum(a < b for a, b in zip(ours, theirs[k])) / rounds
            label = f"s={k:g}" if real else f"s={k:g}*m*sigma^2"
            rows.append(f"{scene},fitpack {label},{rounds},{med(theirs[k]):.4f},{min(theirs[k]):.4f},{ctrl[k]},{faster:.2f}")
        print("\n".join(rows[-1 - len(factors):]), flush=True)
    header = "scene,method,rounds,seconds_median,seconds_min,control_points,share_of_rounds_terraplan_faster"
    tmp = out_path.with_suffix(".csv.tmp")
    tmp.write_text(header + "\n" + "\n".join(rows) + "\n")
    tmp.replace(out_path)
    print(f"wrote {out_path}")


def main_ab(binary, old, cases, rounds, real):
    """New binary, old binary and FITPACK's bracketing fits in the same rounds (order rotated)."""
    out_path = OUT.with_name("fit_real_timing_ab.csv" if real else "fit_timing_ab.csv")
    med = lambda v: sorted(v)[len(v) // 2]
    rows = []
    for scene, tol, factors in cases:
        h, z = load(scene)
        asc = fit_input(scene, h, z)
        methods = ["new", "old"] + factors
        times = {m: [] for m in methods}
        ctrl = {}
        for r in range(rounds):
            order = methods[r % len(methods) :] + methods[: r % len(methods)]
            for m in order:
                if m in ("new", "old"):
                    s, ctrl[m] = terraplan_fit(binary if m == "new" else old, asc, tol)
                else:
                    s, ctrl[m] = fitpack_fit(h, z, m, absolute=real)
                times[m].append(s)
        load1 = os.getloadavg()[0]
        for m in methods:
            faster = "" if m == "new" else f"{sum(a < b for a, b in zip(times['new'], times[m])) / rounds:.2f}"
            label = f"terraplan E={tol:g} ({m})" if m in ("new", "old") else f"fitpack s={m:g}"
            rows.append(
                f"{scene},{label},{rounds},{med(times[m]):.4f},{min(times[m]):.4f},{ctrl[m]},{faster},{load1:.1f}"
            )
        print("\n".join(rows[-len(methods) :]), flush=True)
    header = "scene,method,rounds,seconds_median,seconds_min,control_points,share_of_rounds_new_faster,load_avg_1min"
    tmp = out_path.with_suffix(".csv.tmp")
    tmp.write_text(header + "\n" + "\n".join(rows) + "\n")
    tmp.replace(out_path)
    print(f"wrote {out_path}")


if __name__ == "__main__":
    main()
