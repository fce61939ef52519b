//! `psonn tune scara`: PID gains of the SCARA joints by PSO with Gaing's W(K) (the second
//! paper's first case study). Each particle's fitness is a closed-loop simulation, run for the
//! whole swarm at once by the backend (the CPU twin or the `scara_pid` shader).

use serde::Serialize;

use psonn_fallback::scara_pid::{gains, step_metrics, PidProblem, StepMetrics};

use crate::backend::{Backend, Objective, SwarmJob};
use crate::error::{ConfigError, Error};
use crate::optim::stop::StopSignal;
use crate::optim::{Driver, Progress, PsoConfig, Schedule};
use crate::plants::scara::{step_response, Gains, PidOptions, ScaraParams};

/// The documented hand-tuned baseline (plants.md §3.3 reference gains): joint 1 (150, 5, 5),
/// joint 2 (300, 10, 10).
pub const HAND_TUNED: [Gains; 2] = [[150.0, 5.0, 5.0], [300.0, 10.0, 10.0]];

/// What to tune.
#[derive(Clone, Debug, PartialEq)]
pub struct TuneConfig {
    /// Joints (0-based).
    pub joints: Vec<usize>,
    /// Validate on the coupled model with both joints stepping (else the decoupled one).
    pub coupled: bool,
    /// Step amplitude, rad.
    pub step: f64,
    /// Simulated time, s.
    pub horizon: f64,
    /// RK4 step, s.
    pub dt: f64,
    /// Controller period, s.
    pub dtc: f64,
    /// Gaing's β.
    pub beta: f64,
    /// Derivative filter and anti-windup.
    pub options: PidOptions,
    /// The swarm over the normalised box [0, 1]³ (45 particles, 1000 iterations, inertia
    /// 0.9 → 0.4, c1 = c2 = 2, v_max = 0.2 of the box, positions clamped).
    pub pso: PsoConfig,
    /// Seed.
    pub seed: u64,
    /// Ends the tuning early when raised.
    pub stop: StopSignal,
}

impl Default for TuneConfig {
    fn default() -> Self {
        Self {
            joints: vec![0, 1],
            coupled: false,
            step: 1.0,
            horizon: 3.0,
            dt: 1e-4,
            dtc: 1e-3,
            beta: 0.7,
            options: PidOptions::default(),
            pso: PsoConfig {
                particles: 45,
                iterations: 1000,
                v_max: 0.2,
                bounds: Some((0.0, 1.0)),
                init_range: (0.0, 1.0),
                ..Default::default()
            },
            seed: 1,
            stop: StopSignal::new(),
        }
    }
}

impl TuneConfig {
    /// Checks the test and the swarm.
    pub fn validate(&self) -> Result<(), ConfigError> {
        if self.joints.is_empty() || self.joints.iter().any(|&j| j > 1) {
            return Err(ConfigError::new("joint", "expected 1, 2 or both"));
        }
        if !(self.step.is_finite() && self.step != 0.0 && self.step.abs() <= 10.0) {
            return Err(ConfigError::new(
                "step",
                format!("must be non-zero and at most 10 rad, got {}", self.step),
            ));
        }
        if !(self.horizon > 0.0 && self.horizon <= 60.0) {
            return Err(ConfigError::new(
                "horizon",
                format!("must be in (0, 60] s, got {}", self.horizon),
            ));
        }
        if let Some(n) = self.options.derivative_filter {
            if !(n.is_finite() && n > 0.0) {
                return Err(ConfigError::new(
                    "derivative-filter",
                    format!("N must be a positive number of rad/s, got {n}"),
                ));
            }
        }
        self.pso.validate(3)
    }

    fn problem(&self, p: &ScaraParams, joint: usize) -> PidProblem {
        p.pid_problem(
            joint,
            self.step,
            self.horizon,
            self.dt,
            self.dtc,
            self.beta,
            self.options,
        )
    }
}

/// One joint's outcome.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct JointTuning {
    /// 1-based joint number.
    pub joint: usize,
    /// PSO's gains (Kp, Ki, Kd).
    pub gains: Gains,
    /// W of PSO's gains on the tuning (decoupled) model.
    pub w_tuning: f64,
    /// Measures of PSO's gains on the validation model.
    pub pso: Measures,
    /// Measures of the hand-tuned baseline on the validation model.
    pub baseline: Measures,
    /// The baseline's gains.
    pub baseline_gains: Gains,
    /// Global-best W per iteration (index 0: the initial swarm).
    pub history: Vec<f64>,
    /// Validation step responses: (t, q with PSO gains, q with the baseline).
    pub response: Vec<(f64, f64, f64)>,
}

/// Step measures.
#[derive(Clone, Copy, Debug, PartialEq, Serialize)]
pub struct Measures {
    /// Overshoot, fraction.
    pub overshoot: f64,
    /// Rise time, s.
    pub rise_time: f64,
    /// Settling time, s.
    pub settling_time: f64,
    /// Steady-state error, fraction.
    pub steady_state_error: f64,
    /// W(K).
    pub w: f64,
}

impl From<StepMetrics> for Measures {
    fn from(m: StepMetrics) -> Self {
        Self {
            overshoot: m.overshoot as f64,
            rise_time: m.rise_time as f64,
            settling_time: m.settling_time as f64,
            steady_state_error: m.steady_state_error as f64,
            w: m.w as f64,
        }
    }
}

/// Tunes every joint of `cfg`; `progress(joint, iteration, best W)` now and then.
pub fn tune(
    cfg: &TuneConfig,
    backend: &dyn Backend,
    progress: &mut dyn FnMut(usize, u32, f64),
) -> Result<Vec<JointTuning>, Error> {
    cfg.validate()?;
    let plant = ScaraParams::default();
    let mut out = Vec::new();
    for &joint in &cfg.joints {
        let problem = cfg.problem(&plant, joint);
        // Resident in the backend: on a GPU the gains, the responses and the swarm stay on the
        // device, with no host round trip per iteration.
        let swarm = backend.start_swarm(SwarmJob {
            objective: Objective::scara_pid(&problem),
            params: cfg.pso.swarm_params(cfg.seed + joint as u64),
            resume: None,
        })?;
        let driver = Driver::new(Schedule::every(cfg.pso.iterations, 50), &cfg.stop);
        let observer = &mut |p: Progress| progress(joint + 1, p.iteration, p.best);
        let (_, history, state) = driver.run_swarm(swarm, observer, None)?;
        let k = gains(&problem, state.gbest_position(3));
        let best: Gains = k.map(|v| v as f64);
        let mut both = HAND_TUNED;
        both[joint] = best;
        let mut step = [0.0; 2];
        step[joint] = cfg.step;
        if cfg.coupled {
            step = [cfg.step; 2];
        }
        let run = |g: [Gains; 2]| {
            step_response(
                &plant,
                g,
                step,
                cfg.coupled,
                cfg.horizon,
                cfg.dt,
                cfg.dtc,
                cfg.options,
            )
        };
        let (y_pso, y_base) = (run(both), run(HAND_TUNED));
        let measure = |y: &[[f64; 2]]| {
            Measures::from(step_metrics(&problem, |s| y[s][joint] as f32, y.len()))
        };
        out.push(JointTuning {
            joint: joint + 1,
            gains: best,
            w_tuning: state.gbest_fitness,
            pso: measure(&y_pso),
            baseline: measure(&y_base),
            baseline_gains: HAND_TUNED[joint],
            history,
            response: y_pso
                .iter()
                .zip(&y_base)
                .enumerate()
                .map(|(s, (a, b))| (s as f64 * cfg.dtc, a[joint], b[joint]))
                .collect(),
        });
    }
    Ok(out)
}
