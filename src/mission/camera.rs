//! The camera model of §2.2: GSD ↔ altitude, image footprint and cell size.

use serde::{Deserialize, Serialize};

use crate::{Error, Result};

/// A frame camera: sensor size, image size in pixels and focal length.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Camera {
    pub sensor_width_mm: f64,
    pub sensor_height_mm: f64,
    pub image_width_px: u32,
    pub image_height_px: u32,
    pub focal_mm: f64,
}

/// A footprint on flat ground, metres: `width` along the sensor's long side.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct Footprint {
    pub width_m: f64,
    pub height_m: f64,
}

impl Camera {
    /// DJI Zenmuse X5S (Table 1): 17.3 × 13 mm, 5280 × 3956 px (20.8 MP), 9 mm lens.
    pub const ZENMUSE_X5S: Camera = Camera {
        sensor_width_mm: 17.3,
        sensor_height_mm: 13.0,
        image_width_px: 5280,
        image_height_px: 3956,
        focal_mm: 9.0,
    };

    /// Rejects non-positive or non-finite values, naming the field.
    pub fn validate(&self) -> Result<()> {
        for (name, v) in [
            ("camera.sensor_width_mm", self.sensor_width_mm),
            ("camera.sensor_height_mm", self.sensor_height_mm),
            ("camera.focal_mm", self.focal_mm),
        ] {
            if !(v > 0.0 && v.is_finite()) {
                return Err(Error::input(name, format!("{v} must be a positive number of millimetres")));
            }
        }
        if self.image_width_px == 0 || self.image_height_px == 0 {
            return Err(Error::input("camera.image_*_px", "image size must be at least 1 × 1 pixel"));
        }
        Ok(())
    }

    /// Altitude above ground for a ground sampling distance, from the sensor's width (the
    /// QGroundControl / Mission Planner formula): H = GSD · f · px_w / sensor_w.
    /// For the X5S at 0.05 m this is 137.3 m.
    pub fn altitude_for_gsd(&self, gsd_m: f64) -> f64 {
        gsd_m * self.focal_mm * self.image_width_px as f64 / self.sensor_width_mm
    }

    /// The same from the sensor's height (136.9 m for the X5S at 0.05 m); the lower of the two
    /// is the altitude at which both axes meet the GSD.
    pub fn altitude_for_gsd_height_side(&self, gsd_m: f64) -> f64 {
        gsd_m * self.focal_mm * self.image_height_px as f64 / self.sensor_height_mm
    }

    /// GSD at altitude `h_m`, from the sensor's width (5.46 cm at 150 m for the X5S).
    pub fn gsd_at(&self, h_m: f64) -> f64 {
        self.sensor_width_mm * h_m / (self.focal_mm * self.image_width_px as f64)
    }

    /// Ground footprint at altitude `h_m`: S · H / f per axis (288.3 × 216.7 m at 150 m).
    pub fn footprint(&self, h_m: f64) -> Footprint {
        Footprint {
            width_m: self.sensor_width_mm * h_m / self.focal_mm,
            height_m: self.sensor_height_mm * h_m / self.focal_mm,
        }
    }

    /// The paper's square cell: (1 − overlap) · min(footprint) (130 m at 150 m, overlap 0.4).
    pub fn cell_size(&self, h_m: f64, overlap: f64) -> f64 {
        let fp = self.footprint(h_m);
        (1.0 - overlap) * fp.width_m.min(fp.height_m)
    }

    /// Rectangular cells from separate overlaps, with the image's long side east-west:
    /// `[(1 − side) · width, (1 − front) · height]`.
    pub fn cell_size_xy(&self, h_m: f64, front_overlap: f64, side_overlap: f64) -> [f64; 2] {
        let fp = self.footprint(h_m);
        [(1.0 - side_overlap) * fp.width_m, (1.0 - front_overlap) * fp.height_m]
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    const C: Camera = Camera::ZENMUSE_X5S;

    #[test]
    fn altitude_from_gsd_matches_paper_notes() {
        assert!((C.altitude_for_gsd(0.05) - 137.3).abs() < 0.05, "{}", C.altitude_for_gsd(0.05));
        assert!((C.altitude_for_gsd_height_side(0.05) - 136.9).abs() < 0.05);
        assert!((C.gsd_at(150.0) - 0.0546).abs() < 0.00005);
        // Round trip.
        assert!((C.gsd_at(C.altitude_for_gsd(0.037)) - 0.037).abs() < 1e-12);
    }

    #[test]
    fn footprint_and_cell_at_150m() {
        let fp = C.footprint(150.0);
        assert!((fp.width_m - 288.3).abs() < 0.05 && (fp.height_m - 216.7).abs() < 0.05, "{fp:?}");
        assert!((C.cell_size(150.0, 0.4) - 130.0).abs() < 0.05, "{}", C.cell_size(150.0, 0.4));
        assert!((C.cell_size(137.3, 0.4) - 119.0).abs() < 0.05);
        let [cx, cy] = C.cell_size_xy(150.0, 0.4, 0.4);
        assert!((cx - 0.6 * 288.33).abs() < 0.05 && (cy - 130.0).abs() < 0.05);
    }

    #[test]
    fn bad_camera_is_refused_by_name() {
        let mut c = C;
        c.focal_mm = -1.0;
        let e = c.validate().unwrap_err().to_string();
        assert!(e.contains("camera.focal_mm") && e.contains("-1"), "{e}");
    }
}
