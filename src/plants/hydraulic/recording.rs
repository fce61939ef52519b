//! Closed-loop runs of the ARTISAN plant that produce identification data (plants.md §2.5):
//! RK4 at dt, the P controllers at dtc (zero-order hold), samples every Ts, all scheduled by
//! integer step counters; Gaussian sensor noise on the recorded responses only.

use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use rand_distr::{Distribution, Normal};

use super::trajectory::Trajectory;
use super::{ArtisanParams, State};
use crate::error::ConfigError;
use crate::plants::rk4;

/// How to record.
#[derive(Clone, Debug, PartialEq)]
pub struct RecordingConfig {
    /// The reference.
    pub trajectory: Trajectory,
    /// Samples recorded.
    pub samples: usize,
    /// Sampling period, s.
    pub ts: f64,
    /// RK4 step, s.
    pub dt: f64,
    /// Controller period in RK4 steps (dtc = dt × this).
    pub control_every: usize,
    /// Settling time before the first sample, s (discarded).
    pub pre_roll: f64,
    /// Noise σ on θ2, degrees.
    pub noise_theta_deg: f64,
    /// Noise σ on L2, mm.
    pub noise_l_mm: f64,
    /// Seed of the noise.
    pub seed: u64,
    /// The plant.
    pub plant: ArtisanParams,
}

impl RecordingConfig {
    /// The paper's defaults for `trajectory`: Ts = 0.1 s, dt = 1e-4 s, dtc = 1e-3 s, 2 s
    /// pre-roll, σ = 0.05° and 0.5 mm.
    pub fn new(trajectory: Trajectory, samples: usize, seed: u64) -> Self {
        Self {
            trajectory,
            samples,
            ts: 0.1,
            dt: 1e-4,
            control_every: 10,
            pre_roll: 2.0,
            noise_theta_deg: 0.05,
            noise_l_mm: 0.5,
            seed,
            plant: ArtisanParams::default(),
        }
    }

    /// Checks sizes and noise levels.
    pub fn validate(&self) -> Result<(), ConfigError> {
        if self.samples < 2 || self.samples > 1_000_000 {
            return Err(ConfigError::new(
                "samples",
                format!("must be 2 to 1000000, got {}", self.samples),
            ));
        }
        for (field, v) in [
            ("noise-theta-deg", self.noise_theta_deg),
            ("noise-l-mm", self.noise_l_mm),
        ] {
            if !(v.is_finite() && (0.0..=100.0).contains(&v)) {
                return Err(ConfigError::new(
                    field,
                    format!("must be in [0, 100], got {v}"),
                ));
            }
        }
        Ok(())
    }
}

/// One recorded sample, in the data set's units.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Sample {
    /// Index.
    pub k: usize,
    /// Time, s.
    pub t: f64,
    /// Commanded elevation, degrees.
    pub theta_ref: f64,
    /// Commanded reach, cm.
    pub l_ref: f64,
    /// Measured elevation (noise-free response plus noise), degrees.
    pub theta: f64,
    /// Measured reach, cm.
    pub l: f64,
    /// The noise-free elevation, degrees.
    pub theta_true: f64,
    /// The noise-free reach, cm.
    pub l_true: f64,
}

/// A recording and its extremes.
#[derive(Clone, Debug, PartialEq)]
pub struct Recording {
    /// The samples.
    pub samples: Vec<Sample>,
    /// Largest |valve command| seen.
    pub max_command: f64,
    /// Largest |load pressure| seen, Pa.
    pub max_pressure: f64,
}

/// Runs the closed loop and records it.
pub fn record(cfg: &RecordingConfig) -> Recording {
    record_with(cfg, &|_, r| r)
}

/// As [`record`], with the loops commanded `command(t, reference(t))` instead of the reference
/// itself (a feed-forward correction of the reference); the recorded reference columns stay the
/// desired trajectory, so the tracking error is against what was wanted.
pub fn record_with(
    cfg: &RecordingConfig,
    command: &dyn Fn(f64, (f64, f64)) -> (f64, f64),
) -> Recording {
    let p = &cfg.plant;
    let steps_per_sample = (cfg.ts / cfg.dt).round() as usize;
    let pre_steps = (cfg.pre_roll / cfg.dt).round() as usize;
    let t0 = cfg.trajectory.start();
    let total = pre_steps + (cfg.samples - 1) * steps_per_sample;
    let (th0, d0) = cfg.trajectory.at(t0 - cfg.pre_roll);
    let mut x: State = p.at_rest(th0, d0);
    let mut rng = ChaCha8Rng::seed_from_u64(cfg.seed);
    let normal = |sigma: f64| Normal::new(0.0, sigma.max(0.0)).ok();
    let (noise_theta, noise_l) = (normal(cfg.noise_theta_deg), normal(cfg.noise_l_mm / 10.0));
    let mut u = [0.0; 2];
    let (mut max_command, mut max_pressure) = (0.0f64, 0.0f64);
    let mut samples = Vec::with_capacity(cfg.samples);
    for i in 0..=total {
        let t = t0 - cfg.pre_roll + i as f64 * cfg.dt;
        if i % cfg.control_every == 0 {
            u = p.controller(command(t, cfg.trajectory.at(t)), &x);
            max_command = max_command.max(u[0].abs()).max(u[1].abs());
        }
        if i >= pre_steps && (i - pre_steps).is_multiple_of(steps_per_sample) {
            let k = (i - pre_steps) / steps_per_sample;
            let t_k = t0 + k as f64 * cfg.ts;
            let (rt, rl) = cfg.trajectory.at(t_k);
            let (theta_true, l_true) = (x[0].to_degrees(), x[2] * 100.0);
            let mut draw = |n: Option<Normal<f64>>| n.map_or(0.0, |n| n.sample(&mut rng));
            samples.push(Sample {
                k,
                t: t_k,
                theta_ref: rt.to_degrees(),
                l_ref: rl * 100.0,
                theta: theta_true + draw(noise_theta),
                l: l_true + draw(noise_l),
                theta_true,
                l_true,
            });
        }
        if i < total {
            x = rk4::step(|s| p.derivative(s, u), &x, cfg.dt);
            max_pressure = max_pressure.max(x[4].abs()).max(x[5].abs());
        }
    }
    Recording {
        samples,
        max_command,
        max_pressure,
    }
}

/// Tracking error of a recording (noise-free response vs reference): (θ RMS °, θ max °,
/// L RMS mm, L max mm).
pub fn tracking_error(r: &Recording) -> (f64, f64, f64, f64) {
    let n = r.samples.len().max(1) as f64;
    let et: Vec<f64> = r
        .samples
        .iter()
        .map(|s| s.theta_true - s.theta_ref)
        .collect();
    let el: Vec<f64> = r
        .samples
        .iter()
        .map(|s| (s.l_true - s.l_ref) * 10.0)
        .collect();
    let rms = |e: &[f64]| (e.iter().map(|v| v * v).sum::<f64>() / n).sqrt();
    let max = |e: &[f64]| e.iter().fold(0.0f64, |m, v| m.max(v.abs()));
    (rms(&et), max(&et), rms(&el), max(&el))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn data_sets_have_the_papers_sizes() {
        // §8 check 8 (sizes; the split is checked with the data set).
        assert_eq!(
            record(&RecordingConfig::new(Trajectory::arbitrary(), 120, 1))
                .samples
                .len(),
            120
        );
        assert_eq!(
            record(&RecordingConfig::new(Trajectory::circle(), 240, 1))
                .samples
                .len(),
            240
        );
    }

    #[test]
    fn tracking_errors_fall_in_the_spec_bands() {
        // §8 check 12.
        let (t_rms, _, l_rms, _) =
            tracking_error(&record(&RecordingConfig::new(Trajectory::circle(), 240, 1)));
        assert!((0.2..=1.5).contains(&t_rms), "circle θ RMS {t_rms}°");
        assert!((0.5..=10.0).contains(&l_rms), "circle L RMS {l_rms} mm");
        let (t_rms, _, l_rms, _) = tracking_error(&record(&RecordingConfig::new(
            Trajectory::arbitrary(),
            120,
            1,
        )));
        assert!((0.5..=3.0).contains(&t_rms), "arbitrary θ RMS {t_rms}°");
        assert!((2.0..=30.0).contains(&l_rms), "arbitrary L RMS {l_rms} mm");
    }

    #[test]
    fn noise_has_the_requested_spread() {
        // §8 check 11: the std of (measured − noise-free) within ±15 % of σ.
        let mut cfg = RecordingConfig::new(Trajectory::circle(), 2000, 7);
        cfg.trajectory = Trajectory::Circle {
            x_c: 1.10,
            z_c: 0.0,
            radius: 0.25,
            period: 200.0,
        };
        let r = record(&cfg);
        let std = |e: Vec<f64>| {
            let m = e.iter().sum::<f64>() / e.len() as f64;
            (e.iter().map(|v| (v - m).powi(2)).sum::<f64>() / e.len() as f64).sqrt()
        };
        let st = std(r.samples.iter().map(|s| s.theta - s.theta_true).collect());
        let sl = std(r.samples.iter().map(|s| (s.l - s.l_true) * 10.0).collect());
        assert!((st - 0.05).abs() < 0.15 * 0.05, "θ noise std {st}");
        assert!((sl - 0.5).abs() < 0.15 * 0.5, "L noise std {sl}");
    }
}
