//! Shared by the routing test binaries: the brute-force optimum of tiny instances.

use terraplan::routing::{Instance, Objective};

/// Brute force: the optimal depot tour of every subset (Held–Karp), then the best split of all
/// waypoints into at most m (or exactly m non-empty) routes, each within D.
#[allow(clippy::needless_range_loop)] // index loops mirror the Held–Karp recurrence
pub fn brute_force(inst: &Instance, objective: Objective, allow_empty: bool) -> Option<f64> {
    let n = inst.n();
    assert!(n <= 10);
    let full = (1usize << n) - 1;
    // hk[mask][last]: shortest path depot → mask (ending at last)
    let mut hk = vec![vec![f64::INFINITY; n]; 1 << n];
    for v in 0..n {
        hk[1 << v][v] = inst.d(0, v + 1);
    }
    for mask in 1..=full {
        for last in 0..n {
            let c = hk[mask][last];
            if !c.is_finite() || mask & (1 << last) == 0 {
                continue;
            }
            for nx in 0..n {
                if mask & (1 << nx) == 0 {
                    let nm = mask | (1 << nx);
                    let nc = c + inst.d(last + 1, nx + 1);
                    if nc < hk[nm][nx] {
                        hk[nm][nx] = nc;
                    }
                }
            }
        }
    }
    let d_max = inst.fleet.route_bound_m;
    let tour: Vec<f64> = (0..=full)
        .map(|mask| {
            if mask == 0 {
                return 0.0;
            }
            let t = (0..n)
                .filter(|&l| mask & (1 << l) != 0)
                .map(|l| hk[mask][l] + inst.d(l + 1, 0))
                .fold(f64::INFINITY, f64::min);
            if t <= d_max * (1.0 + 1e-9) { t } else { f64::INFINITY }
        })
        .collect();
    let combine = |a: f64, b: f64| match objective {
        Objective::MinSum => a + b,
        Objective::MinMax => a.max(b),
    };
    // f[k][mask]: best cover of mask by exactly k routes (non-empty), or ≤ k if allow_empty
    let m = inst.fleet.uavs;
    let mut f = vec![f64::INFINITY; full + 1];
    f[0] = 0.0; // zero routes
    let mut best_exact = vec![f.clone()];
    for _k in 1..=m {
        let prev = best_exact.last().unwrap().clone();
        let mut cur = vec![f64::INFINITY; full + 1];
        for mask in 1..=full {
            let low = mask & mask.wrapping_neg();
            let mut s = mask;
            while s > 0 {
                if s & low != 0 && tour[s].is_finite() && prev[mask ^ s].is_finite() {
                    let v = combine(tour[s], prev[mask ^ s]);
                    if v < cur[mask] {
                        cur[mask] = v;
                    }
                }
                s = (s - 1) & mask;
            }
        }
        best_exact.push(cur);
    }
    let v = if allow_empty {
        (1..=m).map(|k| best_exact[k][full]).fold(f64::INFINITY, f64::min)
    } else {
        best_exact[m][full]
    };
    v.is_finite().then_some(v)
}
