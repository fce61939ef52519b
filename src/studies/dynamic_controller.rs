//! Figure 2 with a model that simulates: the robot identified as a NARX network fitted on its
//! simulation error, and the reference correction c = r + δ(r) trained through that model's
//! free run instead of through the static model. δ stays static (the same 2-10-2 network as in
//! [`crate::studies::controller`]), so the two corrections differ only in the model they were
//! trained on: the static model sees each reference alone, the dynamic one the loops' lag too.

use serde::Serialize;

use crate::backend::HostObjective;
use crate::error::Error;
use crate::identification::model::Model;
use crate::identification::model_kind::ModelKind;
use crate::identification::narx::{Lags, NetPredictor, Predictor};
use crate::identification::simulation::Fit;
use crate::identification::state_space::StateSpaceSpec;
use crate::jobs::train::{Method, TrainJob};
use crate::net::{self, MlpLayout, OutputActivation};
use crate::optim::{PsoConfig, VelocityRule};
use crate::plants::hydraulic::datasets::Builtin;
use crate::plants::hydraulic::recording::{record_with, tracking_error};
use crate::studies::controller::{
    corrected, references, swarm_correction, CompensatorConfig, ControllerRun,
};
use psonn_fallback::narx_sim::hold_output;
use psonn_fallback::ss_sim::{self, StateSpaceLayout};

/// The dynamic model's lags (2 past references, 2 past outputs each: an 8-10-2 network).
const LAGS: Lags = Lags {
    inputs: 2,
    outputs: 2,
    delay: 1,
};

/// The dynamic model and what the correction trained through it does in closed loop.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct DynamicComparison {
    /// The NARX model's free-run RMS on the recording's second half (θ2 °, L2 cm).
    pub model_free_run_rms: Vec<f64>,
    /// θ2 RMS tracking error with the correction trained through the dynamic model, degrees.
    pub theta_rms_deg_with: f64,
    /// L2 RMS tracking error with it, mm.
    pub l_rms_mm_with: f64,
}

/// The model a correction is trained through.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum DynamicModel {
    /// A NARX network, 8-10-2.
    Narx,
    /// A neural state-space model: 4 states (two outputs × lags 2), f and g of 10 neurons,
    /// started from the ARX realisation (`--model ss`).
    StateSpace,
}

/// Identifies `trajectory`'s recording as `kind` on its simulation error: PSO with
/// Clerc–Kennedy constriction, 200 particles, 1000 iterations, seed 1, the first half of the
/// recording training and the second half testing.
fn identify(
    trajectory: Builtin,
    kind: DynamicModel,
    run: &mut ControllerRun<'_>,
) -> Result<(Model, Vec<f64>), Error> {
    let mut job = TrainJob::paper(trajectory, Method::PSO, 1);
    job.spec.split = crate::data::Split::Halves;
    job.layers = vec![8, 10, 2];
    job.lags = Some(LAGS);
    job.fit = Fit::Simulation { horizon: None };
    if kind == DynamicModel::StateSpace {
        job.model = ModelKind::StateSpace(StateSpaceSpec {
            states: 4,
            hidden: 10,
        });
    }
    let chi = crate::optim::pso::constriction_factor(2.05, 2.05);
    job.pso = PsoConfig {
        particles: 200,
        iterations: 1000,
        inertia: VelocityRule::Constriction { chi },
        c1: 2.05,
        c2: 2.05,
        // A state-space model's swarm starts around its realisation (`--model ss`'s default).
        init_range: match kind {
            DynamicModel::Narx => PsoConfig::default().init_range,
            DynamicModel::StateSpace => (
                -StateSpaceSpec::DEFAULT_SPREAD,
                StateSpaceSpec::DEFAULT_SPREAD,
            ),
        },
        ..PsoConfig::default()
    };
    job.control.stop = run.stop.clone();
    let result = job.run(run.backend, run.observer)?;
    let free_run = result
        .summary
        .narx
        .as_ref()
        .map(|n| n.network.free_run.iter().map(|f| f.rms).collect())
        .unwrap_or_default();
    Ok((result.model, free_run))
}

/// ½ Σ over the trajectory of ‖ŷ(t) − target(t)‖², ŷ the dynamic model's free run driven by the
/// corrected references, from outputs at the first targets.
struct DynamicCompensationObjective<'a> {
    delta: MlpLayout,
    model: Simulated<'a>,
    /// References per sample (θ2, L2) in sample order, normalised with the model's input ranges.
    references: Vec<f32>,
    /// The outputs that follow them exactly, in the model's output ranges.
    targets: Vec<[f32; 2]>,
}

/// The identified model the correction is trained through.
enum Simulated<'a> {
    /// A NARX network, fed its own past outputs.
    Narx(NetPredictor<'a>),
    /// A state-space model, run through its own states.
    StateSpace {
        layout: StateSpaceLayout,
        params: &'a [f32],
        /// The targets as output series: the encoder reads the first of them.
        measured: Vec<Vec<f32>>,
    },
}

impl DynamicCompensationObjective<'_> {
    fn error(&self, weights: &[f32]) -> f32 {
        let c = corrected(&self.delta, weights, &self.references);
        let start = LAGS.start();
        match &self.model {
            Simulated::Narx(net) => {
                0.5 * squared_error(&self.narx_free_run(net, &c), &self.targets[start..])
            }
            Simulated::StateSpace {
                layout,
                params,
                measured,
            } => {
                let u: Vec<Vec<f32>> = (0..2)
                    .map(|k| c.iter().skip(k).step_by(2).copied().collect())
                    .collect();
                let steps = (self.targets.len() - start) as u32;
                let held =
                    ss_sim::simulate(layout, params, (&u, measured), &[[start as u32, steps]]);
                0.5 * squared_error(&held, &self.targets[start..])
            }
        }
    }

    /// The NARX network's free run driven by the corrected references `c` from the first
    /// targets, each output held as the simulation objective holds it before it is fed back.
    fn narx_free_run(&self, net: &NetPredictor<'_>, c: &[f32]) -> Vec<[f32; 2]> {
        let start = LAGS.start();
        let mut y: Vec<[f32; 2]> = self.targets[..start].to_vec();
        for t in start..self.targets.len() {
            let mut phi = Vec::with_capacity(8);
            for input in [0, 1] {
                for j in 0..LAGS.inputs {
                    phi.push(c[2 * (t - LAGS.delay - j) + input]);
                }
            }
            for output in [0, 1] {
                for lag in 1..=LAGS.outputs {
                    phi.push(y[t - lag][output]);
                }
            }
            let out = net.predict(&phi);
            y.push([hold_output(out[0] as f32), hold_output(out[1] as f32)]);
        }
        y.split_off(start)
    }
}

/// Σ ‖simulated(t) − target(t)‖² in step and output order (one f32 running sum).
fn squared_error(simulated: &[impl AsRef<[f32]>], targets: &[[f32; 2]]) -> f32 {
    let mut total = 0.0f32;
    for (step, target) in simulated.iter().zip(targets) {
        for (simulated, target) in step.as_ref().iter().zip(target) {
            let e = simulated - target;
            total += e * e;
        }
    }
    total
}

impl HostObjective for DynamicCompensationObjective<'_> {
    fn dims(&self) -> usize {
        self.delta.params()
    }

    fn evaluate(&self, positions: &[f32], fitness: &mut [f32]) {
        for (w, f) in positions.chunks_exact(self.dims()).zip(fitness) {
            *f = self.error(w);
        }
    }
}

/// Identifies the dynamic model of `trajectory`, trains the correction through it (the static
/// study's swarm settings) and runs it on the simulator.
pub fn compare(
    trajectory: Builtin,
    kind: DynamicModel,
    cfg: &CompensatorConfig,
    run: &mut ControllerRun<'_>,
) -> Result<DynamicComparison, Error> {
    let (model, model_free_run_rms) = identify(trajectory, kind, run)?;
    let layout = net::layout(&model.layers, model.gain, OutputActivation::Linear)?;
    let state_space = match model.state_space_layout() {
        Some(l) => Some(l.map_err(|e| crate::error::ModelError::Invalid {
            path: "the identified state-space model".into(),
            reason: e.to_string(),
        })?),
        None => None,
    };
    // The regressors u@t-1, u@t-2 of each reference carry its range; outputs likewise.
    let (inp, out) = (&model.inputs, &model.outputs);
    let (theta_in, l_in) = (&inp[0].range, &inp[LAGS.inputs].range);
    let rec = trajectory.recording_config();
    let physical = references(&rec, 1);
    let references: Vec<[f32; 2]> = physical
        .iter()
        .map(|&(t, l)| [theta_in.normalise(t) as f32, l_in.normalise(l) as f32])
        .collect();
    let targets: Vec<[f32; 2]> = physical
        .iter()
        .map(|&(t, l)| {
            [
                out[0].range.normalise(t) as f32,
                out[1].range.normalise(l) as f32,
            ]
        })
        .collect();
    let delta = net::layout(&[2, cfg.hidden, 2], 1.0, OutputActivation::Linear)?;
    cfg.pso.validate(delta.params())?;
    let objective = DynamicCompensationObjective {
        delta: delta.clone(),
        model: match state_space {
            Some(layout) => Simulated::StateSpace {
                layout,
                params: &model.weights,
                measured: (0..2)
                    .map(|k| targets.iter().map(|t| t[k]).collect())
                    .collect(),
            },
            None => Simulated::Narx(NetPredictor {
                layout: &layout,
                weights: &model.weights,
            }),
        },
        references: references.into_iter().flatten().collect(),
        targets,
    };
    let weights = swarm_correction(&objective, "the controller on the dynamic model", cfg, run)?;
    let command = |_: f64, (theta, d): (f64, f64)| -> (f64, f64) {
        let r = [
            theta_in.normalise(theta.to_degrees()) as f32,
            l_in.normalise(d * 100.0) as f32,
        ];
        let c = corrected(&delta, &weights, &r);
        (
            theta_in.denormalise(c[0] as f64).to_radians(),
            l_in.denormalise(c[1] as f64) / 100.0,
        )
    };
    let (theta_rms_deg_with, _, l_rms_mm_with, _) = tracking_error(&record_with(&rec, &command));
    Ok(DynamicComparison {
        model_free_run_rms,
        theta_rms_deg_with,
        l_rms_mm_with,
    })
}
