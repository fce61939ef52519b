//! The control half of the PSO-NN paper (its Figure 2): the identified network serves as the
//! plant model, and PSO trains a controller on it; the controller then runs in closed loop on
//! the simulator.
//!
//! The controller is a feed-forward correction of the reference: c = r + δ(r), δ a small
//! 2-H-2 network (sigmoid hidden layer, linear output), all on the normalised scale. PSO chooses
//! δ's weights to minimise ½ Σ ‖M(r + δ(r)) − r‖² over the training references, M the identified
//! model; the position loops are then commanded c(t) instead of r(t). Being static, like M, it can
//! correct the static part of the tracking error (gravity droop, gain), not the loops' lag.

use serde::Serialize;

use psonn_fallback::mlp_eval::predict;
use psonn_fallback::SampleBlocks;

use crate::backend::{Backend, HostObjective, Objective, SwarmJob};
use crate::data::Column;
use crate::error::Error;
use crate::identification::model::Model;
use crate::net::{self, MlpLayout, OutputActivation};
use crate::optim::stop::StopSignal;
use crate::optim::{Driver, Observer, PsoConfig, Schedule};
use crate::plants::hydraulic::datasets::Builtin;
use crate::plants::hydraulic::recording::{record, record_with, tracking_error, RecordingConfig};

/// How to train the correction.
#[derive(Clone, Debug, PartialEq)]
pub struct CompensatorConfig {
    /// Hidden neurons of δ.
    pub hidden: usize,
    /// The swarm.
    pub pso: PsoConfig,
    /// Its seed.
    pub seed: u64,
}

impl Default for CompensatorConfig {
    fn default() -> Self {
        Self {
            hidden: 10,
            pso: PsoConfig {
                particles: 30,
                iterations: 600,
                init_range: (-0.1, 0.1),
                v_max: 0.2,
                ..Default::default()
            },
            seed: 1,
        }
    }
}

/// A trained correction c = r + δ(r) (normalised, the model's input ranges).
#[derive(Clone, Debug, PartialEq)]
pub struct Compensator {
    /// δ's layout.
    pub layout: MlpLayout,
    /// δ's weights.
    pub weights: Vec<f32>,
}

/// c = r + δ(r) for normalised reference pairs `r`.
pub fn corrected(layout: &MlpLayout, weights: &[f32], r: &[f32]) -> Vec<f32> {
    let blocks = SampleBlocks::new(layout.inputs(), layout.outputs(), r, &vec![0.0; r.len()]);
    let delta = predict(layout, weights, &blocks);
    r.iter().zip(&delta).map(|(a, d)| a + d).collect()
}

/// ½ Σ ‖M(r + δ(r)) − target(r)‖², the fitness of a correction δ.
struct CompensationObjective<'a> {
    delta: MlpLayout,
    model: &'a Model,
    model_layout: &'a MlpLayout,
    /// References, samples × 2, normalised with the model's input ranges.
    references: Vec<f32>,
    /// What the model should output for them (the references in the output ranges).
    targets: Vec<f32>,
}

impl HostObjective for CompensationObjective<'_> {
    fn dims(&self) -> usize {
        self.delta.params()
    }

    fn evaluate(&self, positions: &[f32], fitness: &mut [f32]) {
        for (w, f) in positions.chunks_exact(self.dims()).zip(fitness) {
            let c = corrected(&self.delta, w, &self.references);
            let blocks = SampleBlocks::new(2, 2, &c, &self.targets);
            let y = predict(self.model_layout, &self.model.weights, &blocks);
            *f = 0.5
                * y.iter()
                    .zip(&self.targets)
                    .map(|(a, b)| (a - b) * (a - b))
                    .sum::<f32>();
        }
    }
}

fn map(from: &Column, to: &Column, v: f32) -> f32 {
    to.range.normalise(from.range.denormalise(v as f64)) as f32
}

/// Where the correction's swarm runs and who watches it.
pub struct ControllerRun<'a> {
    /// The backend (the objective has no kernel: a GPU backend runs it on the host).
    pub backend: &'a dyn Backend,
    /// Raised to end the run early.
    pub stop: &'a StopSignal,
    /// Progress and notices.
    pub observer: &'a mut dyn Observer,
}

/// Trains δ on `references` (physical (θ2 °, L2 cm) pairs) against the identified `model`.
pub fn train(
    model: &Model,
    model_layout: &MlpLayout,
    references: &[(f64, f64)],
    cfg: &CompensatorConfig,
    run: &mut ControllerRun<'_>,
) -> Result<Compensator, Error> {
    let delta = net::layout(&[2, cfg.hidden, 2], 1.0, OutputActivation::Linear)?;
    cfg.pso.validate(delta.params())?;
    let (inp, out) = (&model.inputs, &model.outputs);
    let references: Vec<f32> = references
        .iter()
        .flat_map(|&(t, l)| {
            [
                inp[0].range.normalise(t) as f32,
                inp[1].range.normalise(l) as f32,
            ]
        })
        .collect();
    let targets: Vec<f32> = references
        .chunks_exact(2)
        .flat_map(|r| [map(&inp[0], &out[0], r[0]), map(&inp[1], &out[1], r[1])])
        .collect();
    let objective = CompensationObjective {
        delta: delta.clone(),
        model,
        model_layout,
        references,
        targets,
    };
    Ok(Compensator {
        weights: swarm_correction(
            &objective,
            "the controller on the identified model",
            cfg,
            run,
        )?,
        layout: delta,
    })
}

/// δ's weights: the swarm of `cfg` on a correction's `objective` (named `name` in notices).
pub fn swarm_correction(
    objective: &dyn HostObjective,
    name: &str,
    cfg: &CompensatorConfig,
    run: &mut ControllerRun<'_>,
) -> Result<Vec<f32>, Error> {
    let swarm = run.backend.start_swarm(SwarmJob {
        objective: Objective::Host { name, objective },
        params: cfg.pso.swarm_params(cfg.seed),
        resume: None,
    })?;
    let driver = Driver::new(Schedule::every(cfg.pso.iterations, 50), run.stop);
    let (_, _, state) = driver.run_swarm(swarm, run.observer, None)?;
    Ok(state.gbest_position(objective.dims()).to_vec())
}

/// The trajectory's desired (θ2 °, L2 cm) at every `every`-th sample of its recording.
pub fn references(rec: &RecordingConfig, every: usize) -> Vec<(f64, f64)> {
    (0..rec.samples)
        .step_by(every)
        .map(|k| {
            let (t, l) = rec
                .trajectory
                .at(rec.trajectory.start() + k as f64 * rec.ts);
            (t.to_degrees(), l * 100.0)
        })
        .collect()
}

/// Closed-loop tracking error with and without the correction, one trajectory.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct TrackingComparison {
    /// The trajectory.
    pub trajectory: String,
    /// θ2 RMS error without the correction, degrees.
    pub theta_rms_deg_without: f64,
    /// θ2 RMS error with it.
    pub theta_rms_deg_with: f64,
    /// L2 RMS error without, mm.
    pub l_rms_mm_without: f64,
    /// L2 RMS error with it.
    pub l_rms_mm_with: f64,
    /// The model's E_T on the references before correction (normalised, ½ Σ e²).
    pub model_error_without: f64,
    /// And after.
    pub model_error_with: f64,
}

/// Trains the correction on the model of `trajectory` and runs it on the simulator.
pub fn compare(
    trajectory: Builtin,
    model: &Model,
    model_layout: &MlpLayout,
    cfg: &CompensatorConfig,
    run: &mut ControllerRun<'_>,
) -> Result<TrackingComparison, Error> {
    let rec = trajectory.recording_config();
    let references = references(&rec, 2);
    let comp = train(model, model_layout, &references, cfg, run)?;
    let (inp, out) = (&model.inputs, &model.outputs);
    let model_error = |with: bool| -> f64 {
        let r: Vec<f32> = references
            .iter()
            .flat_map(|&(t, l)| {
                [
                    inp[0].range.normalise(t) as f32,
                    inp[1].range.normalise(l) as f32,
                ]
            })
            .collect();
        let c = if with {
            corrected(&comp.layout, &comp.weights, &r)
        } else {
            r.clone()
        };
        let target: Vec<f32> = r
            .chunks_exact(2)
            .flat_map(|x| [map(&inp[0], &out[0], x[0]), map(&inp[1], &out[1], x[1])])
            .collect();
        let y = predict(
            model_layout,
            &model.weights,
            &SampleBlocks::new(2, 2, &c, &target),
        );
        0.5 * y
            .iter()
            .zip(&target)
            .map(|(a, b)| ((a - b) as f64).powi(2))
            .sum::<f64>()
    };
    let command = |_: f64, (theta, d): (f64, f64)| -> (f64, f64) {
        let r = [
            inp[0].range.normalise(theta.to_degrees()) as f32,
            inp[1].range.normalise(d * 100.0) as f32,
        ];
        let c = corrected(&comp.layout, &comp.weights, &r);
        (
            inp[0].range.denormalise(c[0] as f64).to_radians(),
            inp[1].range.denormalise(c[1] as f64) / 100.0,
        )
    };
    let (t0, _, l0, _) = tracking_error(&record(&rec));
    let (t1, _, l1, _) = tracking_error(&record_with(&rec, &command));
    Ok(TrackingComparison {
        trajectory: trajectory.name().to_string(),
        theta_rms_deg_without: t0,
        theta_rms_deg_with: t1,
        l_rms_mm_without: l0,
        l_rms_mm_with: l1,
        model_error_without: model_error(false),
        model_error_with: model_error(true),
    })
}
