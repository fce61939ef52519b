//! Reference trajectories in joint space (plants.md §2.5): θ2 (rad) and L2 (m) over time (s).

use std::path::Path;

use crate::data::Table;
use crate::error::{DataError, Error};

/// A timed waypoint: (t s, θ2 rad, L2 m).
pub type Waypoint = (f64, f64, f64);

/// A reference for the two joints.
#[derive(Clone, Debug, PartialEq)]
pub enum Trajectory {
    /// Cosine-blended moves between timed waypoints (zero velocity at each); holds the first
    /// point before it and the last after it.
    Waypoints(Vec<Waypoint>),
    /// A circle traced by the tool in the vertical plane, through inverse kinematics.
    Circle {
        /// Centre x, m.
        x_c: f64,
        /// Centre z, m.
        z_c: f64,
        /// Radius, m.
        radius: f64,
        /// Period, s.
        period: f64,
    },
}

impl Trajectory {
    /// The paper's arbitrary trajectory, §2.5(a): 12 s, within 80 % of the joint ranges.
    pub fn arbitrary() -> Self {
        let table = [
            (0.0, 0.0, 1.00),
            (2.0, 10.0, 1.30),
            (4.0, -8.0, 1.45),
            (6.0, 5.0, 0.90),
            (8.0, 14.0, 1.10),
            (10.0, -12.0, 0.80),
            (12.0, -3.0, 1.20),
        ];
        Self::Waypoints(
            table
                .iter()
                .map(|&(t, deg, l)| (t, f64::to_radians(deg), l))
                .collect(),
        )
    }

    /// The paper's circle, §2.5(b): centre (1.10, 0) m, radius 0.25 m, one revolution in 24 s.
    pub fn circle() -> Self {
        Self::Circle {
            x_c: 1.10,
            z_c: 0.0,
            radius: 0.25,
            period: 24.0,
        }
    }

    /// Waypoints from a CSV file with columns `t` (s), `theta2` (degrees), `l2` (cm); times
    /// strictly increasing, values inside θ2 ±18°, L2 69…154 cm.
    pub fn from_csv(path: &Path) -> Result<Self, Error> {
        let cols = ["t".to_string(), "theta2".to_string(), "l2".to_string()];
        let table = Table::read_csv(path, &cols, None)?;
        let source = path.display().to_string();
        if table.rows() < 2 {
            return Err(DataError::Whole {
                path: source,
                message: format!("{} waypoints; at least 2 are needed", table.rows()),
            }
            .into());
        }
        let (t, th, l) = (
            table.column("t").unwrap_or(&[]),
            table.column("theta2").unwrap_or(&[]),
            table.column("l2").unwrap_or(&[]),
        );
        let mut points = Vec::with_capacity(table.rows());
        for r in 0..table.rows() {
            let at = |message: String| DataError::At {
                path: source.clone(),
                line: table.lines[r],
                column: None,
                message,
            };
            if r > 0 && t[r] <= t[r - 1] {
                return Err(at(format!("t = {} does not increase", t[r])).into());
            }
            if !(-18.0..=18.0).contains(&th[r]) {
                return Err(at(format!("theta2 = {}° is outside ±18°", th[r])).into());
            }
            if !(69.0..=154.0).contains(&l[r]) {
                return Err(at(format!("l2 = {} cm is outside 69…154 cm", l[r])).into());
            }
            points.push((t[r], th[r].to_radians(), l[r] / 100.0));
        }
        Ok(Self::Waypoints(points))
    }

    /// Start time of the recorded part (the first waypoint, or 0).
    pub fn start(&self) -> f64 {
        match self {
            Self::Waypoints(p) => p[0].0,
            Self::Circle { .. } => 0.0,
        }
    }

    /// (θ2 rad, L2 m) at time t; before the start the first point is held (pre-roll).
    pub fn at(&self, t: f64) -> (f64, f64) {
        match self {
            Self::Waypoints(p) => {
                if t <= p[0].0 {
                    return (p[0].1, p[0].2);
                }
                for w in p.windows(2) {
                    let ((t0, a0, b0), (t1, a1, b1)) = (w[0], w[1]);
                    if t <= t1 {
                        let s = (t - t0) / (t1 - t0);
                        let blend = (1.0 - (std::f64::consts::PI * s).cos()) / 2.0;
                        return (a0 + (a1 - a0) * blend, b0 + (b1 - b0) * blend);
                    }
                }
                let last = p[p.len() - 1];
                (last.1, last.2)
            }
            Self::Circle {
                x_c,
                z_c,
                radius,
                period,
            } => {
                let phi = 2.0 * std::f64::consts::PI * t.max(0.0) / period;
                let (x, z) = (x_c + radius * phi.cos(), z_c + radius * phi.sin());
                super::inverse_kinematics(x, z)
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn circle_points_lie_on_the_circle() {
        // §8 check 9.
        let c = Trajectory::circle();
        for k in 0..240 {
            let (th, l) = c.at(k as f64 * 0.1);
            let (x, z) = crate::plants::hydraulic::forward_kinematics(th, l);
            assert!(((x - 1.10).powi(2) + z * z - 0.0625).abs() < 1e-12);
        }
    }

    #[test]
    fn waypoint_blends_pass_through_the_waypoints() {
        let a = Trajectory::arbitrary();
        let (th, l) = a.at(4.0);
        assert!((th.to_degrees() + 8.0).abs() < 1e-9 && (l - 1.45).abs() < 1e-12);
        let (th, _) = a.at(-1.0);
        assert_eq!(th, 0.0);
    }
}
