//! `psonn tune press`: the cascade gains of the servo press tuned by the swarm engine, beyond the
//! paper. Fitness: the RMS ram position error (mm) over one stroke of the chosen motion; the
//! current loop keeps its hand-tuned gains (its bandwidth is set by the drive's electrics).

use serde::Serialize;

use psonn_fallback::{CpuSwarm, Objective};

use crate::error::{ConfigError, Error};
use crate::optim::PsoConfig;
use crate::plants::casff::{simulate, CascadeGains, Control, PressResult, PressRun};
use crate::plants::press::PressParams;
use crate::plants::press_motion::Motion;
use crate::stop::StopSignal;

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

impl Objective for PressObjective<'_> {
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

/// Tunes on `press`; `progress(iteration, best)` every 10 iterations.
pub fn tune(
    press: &PressParams,
    cfg: &PressTuneConfig,
    progress: &mut dyn FnMut(u32, f64),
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
    // Workers on every core: each evaluates its own particles' simulations.
    let mut swarm = CpuSwarm::new(objective, cfg.pso.swarm_params(cfg.seed), 0);
    let mut history = vec![swarm.state().gbest_fitness as f64];
    while !swarm.finished() {
        cfg.stop.check()?;
        let chunk = swarm.run(10);
        if chunk.is_empty() {
            break;
        }
        history.extend(chunk.iter().map(|&f| f as f64));
        progress(
            swarm.state().iteration,
            *history.last().unwrap_or(&f64::NAN),
        );
    }
    let tuned = gains_of(hand, swarm.state().gbest_position(3));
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
