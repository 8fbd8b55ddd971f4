//! A C¹ bicubic (Catmull-Rom) sampler of a [`GridCloud`], with exact derivatives of the
//! interpolant. It reproduces linear functions exactly (edges use linearly extrapolated ghost
//! nodes), so a tilted plane stays a plane.

use super::{GridCloud, Rect, Surface};

/// Bicubic convolution interpolant over a grid.
#[derive(Debug, Clone)]
pub struct GridSampler {
    grid: GridCloud,
}

impl GridSampler {
    pub fn new(grid: GridCloud) -> Self {
        GridSampler { grid }
    }
    pub fn grid(&self) -> &GridCloud {
        &self.grid
    }

    /// Node height with linear extrapolation one node beyond each edge.
    fn node(&self, i: isize, j: isize) -> f64 {
        let (nx, ny) = (self.grid.nx as isize, self.grid.ny as isize);
        let col = |j: isize| -> f64 {
            if i < 0 {
                2.0 * self.grid.at(0, j as usize) - self.grid.at(1, j as usize)
            } else if i >= nx {
                2.0 * self.grid.at((nx - 1) as usize, j as usize) - self.grid.at((nx - 2) as usize, j as usize)
            } else {
                self.grid.at(i as usize, j as usize)
            }
        };
        if j < 0 {
            2.0 * col(0) - col(1)
        } else if j >= ny {
            2.0 * col(ny - 1) - col(ny - 2)
        } else {
            col(j)
        }
    }

    /// Cell index and local coordinate in [0, 1] along one axis (clamped to the grid).
    fn locate(v: f64, v0: f64, dv: f64, n: usize) -> (isize, f64) {
        let s = ((v - v0) / dv).clamp(0.0, (n - 1) as f64);
        let i = (s.floor() as isize).min(n as isize - 2);
        (i, s - i as f64)
    }

    fn weights(t: f64) -> ([f64; 4], [f64; 4]) {
        let t2 = t * t;
        let t3 = t2 * t;
        (
            [-0.5 * t3 + t2 - 0.5 * t, 1.5 * t3 - 2.5 * t2 + 1.0, -1.5 * t3 + 2.0 * t2 + 0.5 * t, 0.5 * t3 - 0.5 * t2],
            [-1.5 * t2 + 2.0 * t - 0.5, 4.5 * t2 - 5.0 * t, -4.5 * t2 + 4.0 * t + 0.5, 1.5 * t2 - t],
        )
    }

    /// Height and gradient at once.
    pub fn eval(&self, x: f64, y: f64) -> (f64, [f64; 2]) {
        let g = &self.grid;
        let (i, tx) = Self::locate(x, g.x0, g.dx, g.nx);
        let (j, ty) = Self::locate(y, g.y0, g.dy, g.ny);
        let (wx, dwx) = Self::weights(tx);
        let (wy, dwy) = Self::weights(ty);
        let (mut z, mut zx, mut zy) = (0.0, 0.0, 0.0);
        for b in 0..4 {
            let mut row = 0.0;
            let mut drow = 0.0;
            for a in 0..4 {
                let h = self.node(i - 1 + a as isize, j - 1 + b as isize);
                row += wx[a] * h;
                drow += dwx[a] * h;
            }
            z += wy[b] * row;
            zx += wy[b] * drow;
            zy += dwy[b] * row;
        }
        (z, [zx / g.dx, zy / g.dy])
    }
}

impl Surface for GridSampler {
    fn height(&self, x: f64, y: f64) -> f64 {
        self.eval(x, y).0
    }
    fn gradient(&self, x: f64, y: f64) -> [f64; 2] {
        self.eval(x, y).1
    }
    fn extent(&self) -> Rect {
        self.grid.extent()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn plane(nx: usize, ny: usize, a: f64, b: f64, c: f64) -> GridCloud {
        let (dx, dy) = (10.0, 12.5);
        let z = (0..ny).flat_map(|j| (0..nx).map(move |i| a * i as f64 * dx + b * j as f64 * dy + c)).collect();
        GridCloud::new(nx, ny, 0.0, 0.0, dx, dy, z).unwrap()
    }

    #[test]
    fn reproduces_a_tilted_plane_and_its_gradient() {
        let s = GridSampler::new(plane(7, 5, 0.3, -0.2, 5.0));
        for &(x, y) in &[(0.0, 0.0), (3.3, 7.1), (59.9, 49.9), (60.0, 50.0), (25.0, 12.5)] {
            let (z, g) = s.eval(x, y);
            assert!((z - (0.3 * x - 0.2 * y + 5.0)).abs() < 1e-9, "z at {x},{y}: {z}");
            assert!((g[0] - 0.3).abs() < 1e-9 && (g[1] + 0.2).abs() < 1e-9, "grad {g:?}");
        }
    }

    #[test]
    fn interpolates_nodes_and_gradient_matches_differences() {
        let nx = 9;
        let z: Vec<f64> = (0..nx * nx).map(|k| ((k % nx) as f64 * 0.7).sin() * 10.0 + (k / nx) as f64).collect();
        let s = GridSampler::new(GridCloud::new(nx, nx, 0.0, 0.0, 1.0, 1.0, z.clone()).unwrap());
        for k in 0..nx * nx {
            assert!((s.height((k % nx) as f64, (k / nx) as f64) - z[k]).abs() < 1e-12);
        }
        let (x, y, h) = (3.37, 4.61, 1e-6);
        let g = s.gradient(x, y);
        let fx = (s.height(x + h, y) - s.height(x - h, y)) / (2.0 * h);
        let fy = (s.height(x, y + h) - s.height(x, y - h)) / (2.0 * h);
        assert!((g[0] - fx).abs() < 1e-5 && (g[1] - fy).abs() < 1e-5);
    }
}
