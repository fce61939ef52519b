//! Reference motions of the press (plants.md §4.4): crank angle θ_d(t) with its derivatives.

use std::f64::consts::PI;
use std::path::Path;

use super::PressParams;
use crate::data::Table;
use crate::error::{DataError, Error};

/// A desired motion.
#[derive(Clone, Debug, PartialEq)]
pub enum Motion {
    /// (a) Conventional: constant crank speed, θ_d = ω·t.
    Conventional {
        /// Strokes per minute.
        spm: f64,
    },
    /// (b) Pendulum servo motion: θ_d = (π/2)(1 − cos(2πt/T)), TDC → BDC → TDC.
    Pendulum {
        /// Period T, s.
        period: f64,
    },
    /// (c) A ram-domain profile x_d(t) of quintic segments (zero velocity and acceleration at
    /// every knot), turned into θ_d by inverse kinematics (pendulum return).
    Ram {
        /// Knots (t s, x m), times increasing, x ∈ [0, 2r].
        knots: Vec<(f64, f64)>,
    },
}

/// Bound on |θ̈_d| of ram-domain profiles, rad/s²: at a dead centre x'(θ) → 0 and the
/// inverse-kinematics acceleration grows without bound; the guard keeps the feed-forward finite.
pub const RAM_ACCELERATION_GUARD: f64 = 200.0;

impl Motion {
    /// The default ram profile: fast approach 0 → 170 mm in 1 s, pressing 170 → 200 mm at
    /// 20 mm/s on average (1.5 s), 0.2 s dwell at BDC, return in 1.3 s. The approach and return
    /// keep the motor under its rated speed (back-EMF below the 560 V bus).
    pub fn default_ram() -> Self {
        Self::Ram {
            knots: vec![
                (0.0, 0.0),
                (1.0, 0.170),
                (2.5, 0.200),
                (2.7, 0.200),
                (4.0, 0.0),
            ],
        }
    }

    /// Ram knots from a CSV with columns `t` (s) and `x` (mm).
    pub fn from_csv(path: &Path, press: &PressParams) -> Result<Self, Error> {
        let table = Table::read_csv(path, &["t".to_string(), "x".to_string()], None)?;
        let (t, x) = (
            table.column("t").unwrap_or(&[]),
            table.column("x").unwrap_or(&[]),
        );
        let source = path.display().to_string();
        if table.rows() < 2 {
            return Err(DataError::Whole {
                path: source,
                message: "a ram profile needs at least 2 knots".into(),
            }
            .into());
        }
        let mut knots = Vec::new();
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
            if !(0.0..=2000.0 * press.r).contains(&x[r]) {
                return Err(at(format!(
                    "x = {} mm is outside the stroke 0…{} mm",
                    x[r],
                    2000.0 * press.r
                ))
                .into());
            }
            knots.push((t[r] - t[0], x[r] / 1000.0));
        }
        Ok(Self::Ram { knots })
    }

    /// Duration of one stroke, s.
    pub fn stroke_time(&self) -> f64 {
        match self {
            Self::Conventional { spm } => 60.0 / spm,
            Self::Pendulum { period } => *period,
            Self::Ram { knots } => knots[knots.len() - 1].0,
        }
    }

    fn ram(knots: &[(f64, f64)], t: f64) -> f64 {
        if t <= knots[0].0 {
            return knots[0].1;
        }
        for w in knots.windows(2) {
            let ((t0, x0), (t1, x1)) = (w[0], w[1]);
            if t <= t1 {
                let s = (t - t0) / (t1 - t0);
                // Quintic smoothstep: zero velocity and acceleration at both ends.
                let blend = s * s * s * (10.0 - 15.0 * s + 6.0 * s * s);
                return x0 + (x1 - x0) * blend;
            }
        }
        knots[knots.len() - 1].1
    }

    /// θ_d(t), rad.
    pub fn theta(&self, press: &PressParams, t: f64) -> f64 {
        match self {
            Self::Conventional { spm } => spm * 2.0 * PI / 60.0 * t,
            Self::Pendulum { period } => 0.5 * PI * (1.0 - (2.0 * PI * t / period).cos()),
            Self::Ram { knots } => press.inverse(Self::ram(knots, t)),
        }
    }

    /// (θ_d, θ̇_d, θ̈_d) at t: analytic for (a), (b); central differences (h = 1e-4 s) of the
    /// inverse kinematics for (c), with |θ̈_d| ≤ [`RAM_ACCELERATION_GUARD`].
    pub fn at(&self, press: &PressParams, t: f64) -> (f64, f64, f64) {
        match self {
            Self::Conventional { spm } => {
                let w = spm * 2.0 * PI / 60.0;
                (w * t, w, 0.0)
            }
            Self::Pendulum { period } => {
                let a = 2.0 * PI / period;
                (
                    0.5 * PI * (1.0 - (a * t).cos()),
                    0.5 * PI * a * (a * t).sin(),
                    0.5 * PI * a * a * (a * t).cos(),
                )
            }
            Self::Ram { .. } => {
                let h = 1e-4;
                let (a, b, c) = (
                    self.theta(press, t - h),
                    self.theta(press, t),
                    self.theta(press, t + h),
                );
                let acc = ((c - 2.0 * b + a) / (h * h))
                    .clamp(-RAM_ACCELERATION_GUARD, RAM_ACCELERATION_GUARD);
                (b, (c - a) / (2.0 * h), acc)
            }
        }
    }

    /// Ram position x_d(t), m.
    pub fn ram_position(&self, press: &PressParams, t: f64) -> f64 {
        match self {
            Self::Ram { knots } => Self::ram(knots, t),
            _ => press.x(self.theta(press, t)),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_ram_profile_reaches_bdc_and_returns() {
        let p = PressParams::default();
        let m = Motion::default_ram();
        assert!((m.ram_position(&p, 2.6) - 0.2).abs() < 1e-12);
        assert!(m.ram_position(&p, 4.0).abs() < 1e-12);
        assert!((m.theta(&p, 2.6) - PI).abs() < 1e-6);
        let (_, w, _) = m.at(&p, 1.5);
        assert!(w > 0.0, "pressing moves the crank forward");
    }
}
