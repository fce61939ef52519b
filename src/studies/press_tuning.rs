//! `psonn tune press`: the cascade gains of the servo press tuned by the swarm engine, beyond the
//! paper. Fitness: the RMS ram position error (mm) over one stroke of the chosen motion; the
//! current loop keeps its hand-tuned gains (its bandwidth is set by the drive's electrics).

use serde::Serialize;

use crate::backend::{Backend, HostObjective, Objective, SwarmJob};
use crate::error::{ConfigError, Error};
use crate::optim::stop::StopSignal;
use crate::optim::{Driver, Observer, PsoConfig, Schedule};
use crate::plants::press::casff::{simulate, CascadeGains, Control, PressResult, PressRun};
use crate::plants::press::motion::Motion;
use crate::plants::press::PressParams;

/// Search box of (K_pp 1/s, K_pv A s/rad, K_iv A/rad).
pub const GAIN_MIN: [f64; 3] = [5.0, 0.5, 0.0];
/// Upper corner of the box.
pub const GAIN_MAX: [f64; 3] = [200.0, 20.0, 2000.0];

/// What to tune.
#[derive(Clone, Debug, PartialEq)]
pub struct PressTuneConfig {
    /// The motion (one stroke is simulated per evaluation).
    pub motion: Motion,
    /// The controller whose gains are tuned.
    pub control: Control,
    /// The swarm over the normalised box [0, 1]³.
    pub pso: PsoConfig,
    /// Seed.
    pub seed: u64,
    /// Ends the tuning early when raised.
    pub stop: StopSignal,
}

impl PressTuneConfig {
    /// Defaults: 20 particles, 30 iterations, positions clamped to the box.
    pub fn new(motion: Motion, control: Control, seed: u64) -> Self {
        Self {
            motion,
            control,
            pso: PsoConfig {
                particles: 20,
                iterations: 30,
                v_max: 0.2,
                bounds: Some((0.0, 1.0)),
                init_range: (0.0, 1.0),
                ..Default::default()
            },
            seed,
            stop: StopSignal::new(),
        }
    }

    /// Checks the swarm.
    pub fn validate(&self) -> Result<(), ConfigError> {
        self.pso.validate(3)
    }
}

/// The outcome.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct PressTuning {
    /// The spec's hand-tuned gains.
    pub hand_tuned: CascadeGains,
    /// Their result on the motion.
    pub hand_tuned_result: PressResult,
    /// The swarm's gains.
    pub tuned: CascadeGains,
    /// Their result.
    pub tuned_result: PressResult,
    /// Global-best RMS ram error (mm) per iteration.
    pub history: Vec<f64>,
}

fn gains_of(base: CascadeGains, x: &[f32]) -> CascadeGains {
    let g = |k: usize| GAIN_MIN[k] + x[k] as f64 * (GAIN_MAX[k] - GAIN_MIN[k]);
    CascadeGains {
        k_pp: g(0),
        k_pv: g(1),
        k_iv: g(2),
        ..base
    }
}

struct PressObjective<'a> {
    press: &'a PressParams,
    run: PressRun,
}

impl HostObjective for PressObjective<'_> {
    fn dims(&self) -> usize {
        3
    }

    fn evaluate(&self, positions: &[f32], fitness: &mut [f32]) {
        for (x, f) in positions.chunks_exact(3).zip(fitness) {
            let run = PressRun {
                gains: gains_of(self.run.gains, x),
                ..self.run.clone()
            };
            let r = simulate(self.press, &run);
            *f = if r.ram_error_rms_mm.is_finite() {
                r.ram_error_rms_mm as f32
            } else {
                f32::MAX
            };
        }
    }
}

/// Tunes on `press` on `backend` (on the host: the press has no kernel); progress every 10
/// iterations.
pub fn tune(
    press: &PressParams,
    cfg: &PressTuneConfig,
    backend: &dyn Backend,
    observer: &mut dyn Observer,
) -> Result<PressTuning, Error> {
    cfg.validate()?;
    let hand = CascadeGains::hand_tuned(press);
    let run = PressRun {
        motion: cfg.motion.clone(),
        control: cfg.control,
        gains: hand,
        horizon: cfg.motion.stroke_time(),
        dt: 5e-5,
        measure_from: 0.0,
        record_every: 100,
    };
    let objective = PressObjective {
        press,
        run: run.clone(),
    };
    // No kernel: the backend runs it on the host's cores (a GPU backend says so).
    let swarm = backend.start_swarm(SwarmJob {
        objective: Objective::Host {
            name: "the servo-press cascade",
            objective: &objective,
        },
        params: cfg.pso.swarm_params(cfg.seed),
        resume: None,
    })?;
    let driver = Driver::new(Schedule::every(cfg.pso.iterations, 10), &cfg.stop);
    let (_, history, state) = driver.run_swarm(swarm, observer, None)?;
    let tuned = gains_of(hand, state.gbest_position(3));
    Ok(PressTuning {
        hand_tuned: hand,
        hand_tuned_result: simulate(press, &run),
        tuned,
        tuned_result: simulate(
            press,
            &PressRun {
                gains: tuned,
                ..run
            },
        ),
        history,
    })
}
