//! Endurance as flown: how long a route takes and how long the battery may be used for it.
//!
//! The paper's model (§2.3) bounds each route's length by D = endurance · speed and leaves out
//! take-off, landing and any time spent at a waypoint. A route as flown is
//!
//! `T = h_climb / climb_rate + (L + k · v · hold) / v + h_descent / descent_rate`
//!
//! for a route of transit length L (depot node → waypoints → depot node, legs as flown) through
//! k waypoints, each held `hold_s` for the gimbal to settle and the image to be taken, with the
//! climb from the take-off point to the depot node at mission altitude and the descent back. It
//! must fit within `endurance_s · (1 − reserve)`; the reserve (default 20 % of the battery) is
//! for wind, a go-around and the landing itself.
//!
//! In the router the hold is carried on the legs: every leg that ends at a waypoint (not the
//! depot) gains v·hold/2 per waypoint end, so a route through k waypoints gains exactly
//! k·v·hold, the matrix stays symmetric and metric, and the route bound becomes
//! `D = v · (endurance · (1 − reserve) − h_climb / climb_rate − h_descent / descent_rate)`.

use serde::{Deserialize, Serialize};

use crate::{Error, Result};

/// Which endurance model bounds the routes.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum EnduranceModel {
    /// Climb, transit with a hold at every waypoint, descent, and a reserve.
    #[default]
    Flown,
    /// The paper's: D = endurance · speed, cruise only (Tables 3–4 use it).
    Paper,
}

/// The endurance of one UAV and how it is spent.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct Endurance {
    pub model: EnduranceModel,
    /// Battery endurance, seconds.
    pub endurance_s: f64,
    /// Cruise speed, m/s.
    pub speed_mps: f64,
    /// Climb and descent rates, m/s.
    pub climb_rate_mps: f64,
    pub descent_rate_mps: f64,
    /// Fraction of the endurance kept in reserve.
    pub reserve: f64,
    /// Time at each waypoint (hold, gimbal settling, capture), seconds.
    pub hold_s: f64,
}

impl Endurance {
    /// Rejects out-of-range values, naming the key.
    pub fn validate(&self) -> Result<()> {
        let pos = |k: &str, v: f64| {
            if v > 0.0 && v.is_finite() { Ok(()) } else { Err(Error::input(k, format!("{v} must be positive"))) }
        };
        pos("fleet.endurance_s", self.endurance_s)?;
        pos("fleet.speed_mps", self.speed_mps)?;
        pos("fleet.climb_rate_mps", self.climb_rate_mps)?;
        pos("fleet.descent_rate_mps", self.descent_rate_mps)?;
        if !(0.0..0.95).contains(&self.reserve) {
            return Err(Error::input("fleet.reserve", format!("{} must be in [0, 0.95)", self.reserve)));
        }
        if !(self.hold_s >= 0.0 && self.hold_s <= 600.0) {
            return Err(Error::input(
                "export.options.hold_s + gimbal_settle_s",
                format!("{} must be in [0, 600] seconds", self.hold_s),
            ));
        }
        Ok(())
    }

    /// Seconds spent climbing `h_climb_m` and descending `h_descent_m` (0 in the paper's model).
    pub fn vertical_s(&self, h_climb_m: f64, h_descent_m: f64) -> f64 {
        match self.model {
            EnduranceModel::Paper => 0.0,
            EnduranceModel::Flown => {
                h_climb_m.max(0.0) / self.climb_rate_mps + h_descent_m.max(0.0) / self.descent_rate_mps
            }
        }
    }

    /// The hold as a distance carried on the legs: v · hold per waypoint (0 in the paper's model).
    pub fn hold_m(&self) -> f64 {
        match self.model {
            EnduranceModel::Paper => 0.0,
            EnduranceModel::Flown => self.speed_mps * self.hold_s,
        }
    }

    /// Usable seconds: the endurance less the reserve (all of it in the paper's model).
    pub fn usable_s(&self) -> f64 {
        match self.model {
            EnduranceModel::Paper => self.endurance_s,
            EnduranceModel::Flown => self.endurance_s * (1.0 - self.reserve),
        }
    }

    /// The route bound D on the router's route length (transit plus holds), metres. Errors when
    /// the climb and descent alone use up the usable endurance.
    pub fn route_bound_m(&self, h_climb_m: f64, h_descent_m: f64) -> Result<f64> {
        let left = self.usable_s() - self.vertical_s(h_climb_m, h_descent_m);
        if !(left > 0.0) {
            return Err(Error::input(
                "fleet.endurance_s",
                format!(
                    "{} s less a {:.0} % reserve leaves {:.1} s, and climbing {h_climb_m:.1} m and descending \
                     {h_descent_m:.1} m take {:.1} s: nothing is left for the survey",
                    self.endurance_s,
                    100.0 * self.reserve,
                    self.usable_s(),
                    self.vertical_s(h_climb_m, h_descent_m)
                ),
            ));
        }
        Ok(left * self.speed_mps)
    }

    /// Seconds a route takes: router length `length_m` (transit plus holds), climb and descent.
    pub fn route_time_s(&self, length_m: f64, h_climb_m: f64, h_descent_m: f64) -> f64 {
        length_m / self.speed_mps + self.vertical_s(h_climb_m, h_descent_m)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn flown() -> Endurance {
        Endurance {
            model: EnduranceModel::Flown,
            endurance_s: 1200.0,
            speed_mps: 10.0,
            climb_rate_mps: 3.0,
            descent_rate_mps: 2.0,
            reserve: 0.2,
            hold_s: 2.0,
        }
    }

    #[test]
    fn a_hand_computed_route() {
        // 1200 s battery, 20 % reserve: 960 s usable. Climb 120 m at 3 m/s = 40 s, descend
        // 120 m at 2 m/s = 60 s: 860 s of transit and holds at 10 m/s = 8600 m.
        let e = flown();
        assert!((e.route_bound_m(120.0, 120.0).unwrap() - 8600.0).abs() < 1e-9);
        // A route of 5000 m transit through 40 waypoints held 2 s: 5000 + 40·20 = 5800 m in the
        // router, 580 s + 100 s = 680 s in the air, 56.7 % of the battery, 70.8 % of the usable.
        let router_len = 5000.0 + 40.0 * e.hold_m();
        let t = e.route_time_s(router_len, 120.0, 120.0);
        assert!((t - 680.0).abs() < 1e-9);
        assert!((t / e.endurance_s - 0.566_666_666_666_666_7).abs() < 1e-12);
        assert!((t / e.usable_s() - 0.708_333_333_333_333_4).abs() < 1e-12);
    }

    #[test]
    fn the_paper_model_is_cruise_only() {
        let e = Endurance { model: EnduranceModel::Paper, endurance_s: 600.0, speed_mps: 8.0, ..flown() };
        assert_eq!(e.route_bound_m(150.0, 150.0).unwrap(), 4800.0);
        assert_eq!(e.hold_m(), 0.0);
        assert_eq!(e.route_time_s(4800.0, 150.0, 150.0), 600.0);
    }

    #[test]
    fn a_battery_spent_on_climbing_is_refused_by_name() {
        let e = Endurance { endurance_s: 100.0, ..flown() };
        let msg = e.route_bound_m(150.0, 150.0).unwrap_err().to_string();
        assert!(msg.contains("fleet.endurance_s") && msg.contains("nothing is left"), "{msg}");
        assert!(Endurance { reserve: 1.0, ..flown() }.validate().unwrap_err().to_string().contains("fleet.reserve"));
    }
}
