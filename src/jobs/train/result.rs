//! What a finished job writes: the model, the metrics of each part and the summary.

use super::{Gradient, Method, Optimised, Prepared, TrainJob};
use std::path::Path;

use serde::Serialize;

use crate::backend::{Backend, BackendInfo};
use crate::data::{Column, Dataset, DatasetSpec, Samples};
use crate::error::Error;
use crate::identification::metrics::Metrics;
use crate::identification::model::{Model, NarxSpec, MODEL_FORMAT};
use crate::identification::model_kind::ModelKind;
use crate::identification::narx::{NarxReport, NetPredictor};
use crate::identification::simulation::Fit;
use crate::identification::state_space::{StateSpacePredictor, StateSpaceSpec};
use crate::net::{self, MlpLayout};
use crate::optim::{BpConfig, Halt, LmConfig, PsoConfig};
use crate::optim::{EarlyStopping, PolishConfig};
use crate::report::output::{json, write_atomic};
use psonn_fallback::ss_sim::StateSpaceLayout;

/// Metrics of one output column.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct OutputMetrics {
    /// The column.
    pub output: String,
    /// Mean squared error, normalised scale.
    pub mse: f64,
    /// Correction rate CR = 100·(1 − mean |error|), percent (psonn's definition).
    pub correction_rate: f64,
}

/// Fit on one part of the data.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct PartMetrics {
    /// Samples.
    pub samples: usize,
    /// E_T = ½ ΣΣ e² on this part.
    pub e_t: f64,
    /// Per output.
    pub outputs: Vec<OutputMetrics>,
}

/// `summary.json`.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct Summary {
    /// psonn's version.
    pub psonn_version: String,
    /// `pso`, `bp`, `lm` or `pso-lm`.
    pub method: Method,
    /// Why a gradient method stopped before its epoch limit (absent: it ran them all).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub halt: Option<Halt>,
    /// With early stopping: the epoch whose weights are kept (the held-out samples' lowest E_T;
    /// `final_e_t` is the fitted samples' E_T there); a state-space swarm with
    /// `--validation-split`: the iteration whose global best had the lowest held-out error.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub kept_epoch: Option<u32>,
    /// Where the swarm ran when not on the backend asked for (the simulation error has no GPU
    /// kernel: on a GPU backend it runs on the CPU).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub notice: Option<String>,
    /// The run's seed.
    pub seed: u64,
    /// What ran it.
    pub backend: BackendInfo,
    /// The GPU evaluation's kernel shape (`workgroup`, `thread`, `split`, `wide`) for this job's
    /// swarm alone (a batched sweep's cells share dispatches sized by the whole batch; every
    /// shape gives the same bits); absent on the CPU and for BP-NN.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub gpu_kernel: Option<String>,
    /// Where the data came from.
    pub data_source: String,
    /// Input columns and ranges.
    pub inputs: Vec<Column>,
    /// Output columns and ranges.
    pub outputs: Vec<Column>,
    /// Layer sizes.
    pub layers: Vec<usize>,
    /// Parameters per network.
    pub params: usize,
    /// Final training E_T (the global best for PSO-NN; after a divergence, the best epoch's).
    pub final_e_t: f64,
    /// Iterations (epochs) run.
    pub iterations: u32,
    /// Network evaluations over the training set (particles × (iterations + 1) for PSO-NN).
    pub evaluations: u64,
    /// Forward passes: evaluations × training samples.
    pub forward_passes: u64,
    /// Wall time of the optimisation, seconds.
    pub wall_time_s: f64,
    /// Forward passes per second of wall time.
    pub forward_passes_per_s: f64,
    /// Fit on the training samples.
    pub train: PartMetrics,
    /// Fit on the test samples (absent if there are none).
    pub test: Option<PartMetrics>,
    /// The full configuration.
    pub config: ConfigRecord,
    /// One-step and free-run fits of the network and of the ARX baseline on the test rows
    /// (NARX runs only).
    pub narx: Option<NarxReport>,
    /// A neural state-space model's structure (`--model ss` only; `train` and `test` are then
    /// its one-step predictions from the encoded state, `narx.network` its fits).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub state_space: Option<StateSpaceSpec>,
    /// True for a NARX network beside a linear path (`--model narx-linear`; `params` counts
    /// the path's coefficients too).
    #[serde(skip_serializing_if = "std::ops::Not::not")]
    pub linear_path: bool,
}

impl Summary {
    /// The kind of model the run fitted, from the fields the summary records.
    pub fn model_kind(&self) -> ModelKind {
        ModelKind::from_record(self.state_space, self.linear_path)
    }
}

/// The configuration as recorded in the summary.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct ConfigRecord {
    /// Gain λ.
    pub gain: f32,
    /// Output activation.
    pub output_activation: String,
    /// `exact` or `fast`.
    pub numerics: String,
    /// Split and ranges.
    pub dataset: DatasetSpec,
    /// The swarm settings (for BP-NN: the initial swarm).
    pub pso: PsoConfig,
    /// BP-NN settings (BP-NN runs only).
    pub bp: Option<BpConfig>,
    /// LM settings (LM-NN and PSO–LM runs only).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub lm: Option<LmConfig>,
    /// PSO–LM's polish settings (PSO–LM runs only).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub polish: Option<PolishConfig>,
    /// Early stopping of a gradient method (runs with it only).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub early_stopping: Option<EarlyStopping>,
    /// What the network was fitted on (`one-step` or `simulation` with its horizon).
    pub fit: Fit,
}

/// What a run produces.
#[derive(Clone, Debug, PartialEq)]
pub struct TrainResult {
    /// The trained network.
    pub model: Model,
    /// Best E_T per iteration (epoch), index 0 = before the first.
    pub convergence: Vec<f64>,
    /// The summary.
    pub summary: Summary,
    /// A NARX run's test rows in simulation, for its picture.
    pub free_run: Option<FreeRunTrace>,
}

/// A NARX run's scored test rows: measured outputs and the free runs of the network and of ARX
/// (physical units), one row per time step.
#[derive(Clone, Debug, PartialEq)]
pub struct FreeRunTrace {
    /// Output columns.
    pub outputs: Vec<String>,
    /// Time steps (rows of the record).
    pub steps: Vec<usize>,
    /// Measured, per step and output.
    pub measured: Vec<Vec<f64>>,
    /// The network's free run.
    pub network: Vec<Vec<f64>>,
    /// ARX's free run.
    pub arx: Vec<Vec<f64>>,
    /// The output-error model's free run.
    pub oe: Vec<Vec<f64>>,
    /// What the trained model is called in the picture (`network`, `state-space model`).
    pub model: &'static str,
}

impl FreeRunTrace {
    /// `free-run-<output>.svg` and `.png`: measured against both simulations.
    fn write(&self, dir: &Path) -> Result<(), Error> {
        use crate::report::plot::{self, Chart, Series};
        for (k, name) in self.outputs.iter().enumerate() {
            // The axis spans the measured output and as much again each side; a model's free
            // run beyond that is drawn clipped to the border and says so, and says diverged
            // where the summary's `diverged` does: outside `narx::DIVERGED_SPANS` spans of
            // the measured output, or an RMS above the measured output's standard deviation.
            let measured = self.measured.iter().map(|r| r[k]).filter(|v| v.is_finite());
            let (lo, hi) = measured.fold((f64::INFINITY, f64::NEG_INFINITY), |(a, b), v| {
                (a.min(v), b.max(v))
            });
            let margin = (hi - lo).max(f64::MIN_POSITIVE);
            let far = crate::identification::narx::DIVERGED_SPANS * margin;
            let (band_lo, band_hi) = (lo - far, hi + far);
            let (lo, hi) = (lo - margin, hi + margin);
            let line = |label: &str, rows: &[Vec<f64>]| {
                let clip = lo.is_finite() && label != "measured";
                let mut clipped = false;
                let diverged = clip
                    && (rows
                        .iter()
                        .any(|r| !r[k].is_finite() || r[k] < band_lo || r[k] > band_hi)
                        || misses_by_more_than_spread(&self.measured, rows, k));
                let points = self
                    .steps
                    .iter()
                    .zip(rows)
                    .filter(|(_, r)| !r[k].is_nan())
                    .map(|(&t, r)| {
                        let y = if clip { r[k].clamp(lo, hi) } else { r[k] };
                        clipped |= y != r[k];
                        (t as f64, y)
                    })
                    .collect();
                Series {
                    name: match (diverged, clipped) {
                        (true, _) => format!("{label} (diverged, clipped)"),
                        (false, true) => format!("{label} (clipped)"),
                        (false, false) => label.into(),
                    },
                    points,
                }
            };
            // The model drawn last, so no baseline hides it.
            let series = [
                line("measured", &self.measured),
                line("ARX, free run", &self.arx),
                line("OE, free run", &self.oe),
                line(&format!("{}, free run", self.model), &self.network),
            ];
            plot::write(
                &dir.join(format!(
                    "free-run-{}",
                    crate::report::output::file_safe(name)
                )),
                &Chart {
                    title: &format!("test record in simulation: {name}"),
                    x_label: "time step",
                    y_label: name,
                    series: &series,
                    log_y: false,
                    step: false,
                },
            )?;
        }
        Ok(())
    }
}

impl TrainResult {
    /// Writes `model.json`, `convergence.csv` and, last, `summary.json` into `dir`.
    pub fn write(&self, dir: &Path) -> Result<(), Error> {
        crate::report::output::create_dir(dir)?;
        write_atomic(&dir.join("model.json"), json(&self.model)?.as_bytes())?;
        crate::report::output::write_curves_csv(
            &dir.join("convergence.csv"),
            &[("e_t", &self.convergence)],
        )?;
        if let Some(trace) = &self.free_run {
            trace.write(dir)?;
        }
        write_atomic(&dir.join("summary.json"), json(&self.summary)?.as_bytes())
    }
}

/// The trained model a result describes: the job's network or a state-space model.
#[derive(Clone, Copy)]
pub(super) enum Fitted<'a> {
    /// The network of `Prepared::layout`.
    Network,
    /// That network beside a linear path (its coefficients after the network's weights).
    LinearPath,
    /// A neural state-space model of this layout.
    StateSpace(&'a StateSpaceLayout),
}

/// E_T, MSE and CR per output of `weights` on `samples` (a state-space model's: one step from
/// each sample's encoded regressors).
fn part_metrics(
    (layout, fitted): (&MlpLayout, Fitted<'_>),
    weights: &[f32],
    samples: &Samples,
    outputs: &[Column],
) -> PartMetrics {
    let pred = match fitted {
        Fitted::Network => {
            let blocks = crate::backend::cpu::blocks(layout, samples);
            psonn_fallback::mlp_eval::predict(layout, weights, &blocks)
        }
        Fitted::StateSpace(ss) => samples
            .x
            .chunks_exact(layout.inputs())
            .flat_map(|z| psonn_fallback::ss_sim::predict_from(ss, weights, z))
            .collect(),
        Fitted::LinearPath => {
            use crate::identification::narx::Predictor;
            let net = NetPredictor { layout, weights };
            samples
                .x
                .chunks_exact(layout.inputs())
                .flat_map(|phi| net.predict(phi).into_iter().map(|v| v as f32))
                .collect()
        }
    };
    let m = Metrics::of(&pred, &samples.y, layout.outputs());
    PartMetrics {
        samples: samples.len,
        e_t: m.e_t,
        outputs: outputs
            .iter()
            .zip(m.mse.iter().zip(&m.correction_rate))
            .map(|(c, (&mse, &cr))| OutputMetrics {
                output: c.name.clone(),
                mse,
                correction_rate: cr,
            })
            .collect(),
    }
}

impl TrainJob {
    /// The model, metrics and summary of trained `weights`.
    pub(super) fn result(
        &self,
        backend: &dyn Backend,
        prepared: &Prepared,
        (trained, fitted): (Optimised, Fitted<'_>),
        wall: f64,
    ) -> Result<TrainResult, Error> {
        let Optimised {
            weights,
            convergence,
            evaluations,
            halt,
            notice,
            kept_epoch,
        } = trained;
        let Prepared { data, layout, .. } = prepared;
        // After a divergence the kept weights are the best epoch's, after early stopping the
        // held-out samples' best epoch's, not the last one's.
        let final_e_t = if halt.as_ref().is_some_and(Halt::is_divergence) {
            convergence.iter().copied().fold(f64::INFINITY, f64::min)
        } else if let Some(k) = kept_epoch {
            convergence.get(k as usize).copied().unwrap_or(f64::NAN)
        } else {
            *convergence.last().unwrap_or(&f64::NAN)
        };
        let iterations = (convergence.len() - 1) as u32;
        let forward_passes = evaluations * data.train.len as u64;
        let part = |s: &Samples| part_metrics((layout, fitted), &weights, s, &data.outputs);
        let output_activation = net::output_activation_name(self.output).to_string();
        let summary = Summary {
            psonn_version: env!("CARGO_PKG_VERSION").to_string(),
            method: self.method,
            halt,
            kept_epoch,
            notice,
            seed: self.seed,
            backend: backend.info().for_numerics(self.numerics),
            gpu_kernel: if self.model.state_space().is_none() && self.method.is_swarm() {
                backend.eval_kernel(layout, self.pso.particles, data.train.len)
            } else {
                None
            },
            data_source: data.source.clone(),
            inputs: data.inputs.clone(),
            outputs: data.outputs.clone(),
            layers: self.layers_of(data),
            params: match fitted {
                Fitted::Network | Fitted::LinearPath => weights.len(),
                Fitted::StateSpace(ss) => ss.params(),
            },
            final_e_t,
            iterations,
            evaluations,
            forward_passes,
            wall_time_s: wall,
            forward_passes_per_s: forward_passes as f64 / wall.max(1e-9),
            train: part(&data.train),
            test: (data.test.len > 0).then(|| part(&data.test)),
            narx: None,
            state_space: self.model.state_space(),
            linear_path: self.model.has_linear_path(),
            config: ConfigRecord {
                gain: self.gain,
                output_activation: output_activation.clone(),
                numerics: self.numerics.name().to_string(),
                dataset: self.spec.clone(),
                pso: self.pso.clone(),
                bp: (self.method.gradient() == Some(Gradient::Bp)).then(|| self.bp.clone()),
                lm: (self.method.gradient() == Some(Gradient::Lm) || self.method.polishes())
                    .then(|| self.lm.clone()),
                polish: self.method.polishes().then(|| self.polish.clone()),
                early_stopping: self.early_stopping.clone(),
                fit: self.fit,
            },
        };
        let (narx, free_run) = match &self.lags {
            Some(lags) => {
                let net = NetPredictor {
                    layout,
                    weights: &weights,
                };
                let (report, trace) = match fitted {
                    Fitted::Network | Fitted::LinearPath => {
                        self.narx_report(backend, prepared, lags, (&net, self.model.noun()))?
                    }
                    Fitted::StateSpace(ss) => {
                        let model = StateSpacePredictor {
                            layout: ss,
                            weights: &weights,
                        };
                        self.narx_report(backend, prepared, lags, (&model, self.model.noun()))?
                    }
                };
                (Some(report), Some(trace))
            }
            None => (None, None),
        };
        let summary = Summary { narx, ..summary };
        let model = self.model(data, weights);
        Ok(TrainResult {
            model,
            convergence,
            summary,
            free_run,
        })
    }

    /// The layer sizes a result records: the network's, or for a state-space model its
    /// regressors, f's and g's hidden neurons and its outputs.
    fn layers_of(&self, data: &Dataset) -> Vec<usize> {
        match self.model.state_space() {
            Some(ss) => vec![data.inputs.len(), ss.hidden, data.outputs.len()],
            None => self.layers.clone(),
        }
    }

    /// `model.json` of trained `weights`.
    pub(super) fn model(&self, data: &Dataset, weights: Vec<f32>) -> Model {
        Model {
            format: MODEL_FORMAT.to_string(),
            method: self.method.name().to_string(),
            layers: self.layers_of(data),
            gain: self.gain,
            output_activation: net::output_activation_name(self.output).to_string(),
            numerics: self.numerics.name().to_string(),
            inputs: data.inputs.clone(),
            outputs: data.outputs.clone(),
            weights,
            narx: self.lags.map(|lags| NarxSpec {
                lags,
                inputs: self.spec.inputs.clone(),
            }),
            state_space: self.model.state_space(),
            linear_path: self.model.has_linear_path(),
            output_limits: Vec::new(),
        }
    }
}

/// True when `rows`' output `k` misses `measured`'s by an RMS above the measured output's
/// standard deviation (as [`crate::identification::narx::Fit::diverged`]).
fn misses_by_more_than_spread(measured: &[Vec<f64>], rows: &[Vec<f64>], k: usize) -> bool {
    let n = measured.len().max(1) as f64;
    let mean = measured.iter().map(|r| r[k]).sum::<f64>() / n;
    let spread: f64 = measured.iter().map(|r| (r[k] - mean).powi(2)).sum();
    let e: f64 = measured
        .iter()
        .zip(rows)
        .map(|(m, r)| (m[k] - r[k]).powi(2))
        .sum();
    spread > 0.0 && e > spread
}

#[cfg(test)]
mod tests {
    use super::FreeRunTrace;

    #[test]
    fn a_diverged_free_run_is_drawn_clipped_and_named_so() {
        let dir = tempfile::tempdir().unwrap();
        let steps: Vec<usize> = (0..50).collect();
        let measured: Vec<Vec<f64>> = steps.iter().map(|&t| vec![(t as f64).sin()]).collect();
        // An unstable baseline: growing past any axis, then not a number at all.
        let arx: Vec<Vec<f64>> = steps
            .iter()
            .map(|&t| match t {
                0..40 => vec![10f64.powi(2 * t as i32)],
                40..45 => vec![f64::INFINITY],
                _ => vec![f64::NAN],
            })
            .collect();
        let trace = FreeRunTrace {
            outputs: vec!["y".into()],
            steps,
            network: measured.clone(),
            oe: measured.clone(),
            model: "network",
            measured,
            arx,
        };
        trace.write(dir.path()).unwrap();
        let svg = std::fs::read_to_string(dir.path().join("free-run-y.svg")).unwrap();
        assert!(svg.contains("ARX, free run (diverged, clipped)"), "{svg}");
        assert!(!svg.contains("network, free run (diverged"), "{svg}");
        assert!(dir.path().join("free-run-y.png").is_file());
    }

    /// The free-run picture of `network(t, measured(t))` over 50 steps of a sine, ARX and OE
    /// drawn as the measured output.
    fn picture_of(network: impl Fn(usize, f64) -> f64) -> String {
        let dir = tempfile::tempdir().unwrap();
        let steps: Vec<usize> = (0..50).collect();
        let measured: Vec<Vec<f64>> = steps.iter().map(|&t| vec![(t as f64).sin()]).collect();
        let trace = FreeRunTrace {
            outputs: vec!["y".into()],
            network: measured
                .iter()
                .enumerate()
                .map(|(t, m)| vec![network(t, m[0])])
                .collect(),
            steps,
            oe: measured.clone(),
            model: "network",
            arx: measured.clone(),
            measured,
        };
        trace.write(dir.path()).unwrap();
        std::fs::read_to_string(dir.path().join("free-run-y.svg")).unwrap()
    }

    #[test]
    fn a_free_run_that_swings_across_the_chart_is_named_diverged() {
        // An oscillation across five times the measured span: off the axis, not run away.
        let svg = picture_of(|t, _| if t % 2 == 0 { 10.0 } else { -10.0 });
        assert!(
            svg.contains("network, free run (diverged, clipped)"),
            "{svg}"
        );
        assert!(!svg.contains("ARX, free run (diverged"), "{svg}");
    }

    #[test]
    fn a_free_run_off_the_chart_for_a_moment_is_clipped_not_diverged() {
        // One overshoot past the axis; close to the data everywhere else.
        let svg = picture_of(|t, m| if t == 20 { 4.0 } else { m + 0.05 });
        assert!(svg.contains("network, free run (clipped)"), "{svg}");
        assert!(!svg.contains("diverged"), "{svg}");
    }
}
