//! A NARX job's identification parts: the simulation objective of `--fit simulation`, the
//! ARX and output-error baselines, and the report comparing them with the network.

use super::{one_record, FreeRunTrace, Prepared, TrainJob};

use crate::backend::{Backend, Objective, SwarmJob};
use crate::data::{Column, Dataset};
use crate::error::{ConfigError, Error};
use crate::identification::model::Model;
use crate::identification::model_kind::ModelKind;
use crate::identification::narx::{
    self, Arx, Lags, NarxReport, NetPredictor, Predictor, RecordPredictions,
};
use crate::identification::simulation::{self, Fit, SimulationObjective};
use crate::net::{self, MlpLayout, OutputActivation};
use crate::optim::driver::{Driver, Schedule};
use crate::optim::PsoConfig;

/// Particles and iterations of the output-error baseline's swarm.
pub(crate) const OE_SWARM: (usize, u32) = (50, 500);

/// Its initial spread around ARX's coefficients (normalised scale).
const OE_SPREAD: f32 = 0.05;

/// A job's linear models alone ([`TrainJob::linear_baselines`]).
#[derive(Clone, Debug)]
pub struct LinearBaselines {
    /// Their fits on the test part (`network` is ARX's).
    pub report: NarxReport,
    /// Their free runs on the test part (`network` is ARX's).
    pub trace: FreeRunTrace,
    /// ARX as a linear network (`model.json`, method `arx`).
    pub arx: Model,
    /// The output-error model (method `oe`).
    pub oe: Model,
}

/// The ARX baseline: least squares on the training regressors.
pub(super) fn arx_of(data: &Dataset) -> Result<Arx, Error> {
    Arx::fit(
        &data.train.x,
        &data.train.y,
        data.inputs.len(),
        data.outputs.len(),
    )
}

impl TrainJob {
    /// The NARX fits (one step and free run) of the network and of ARX on the test rows.
    pub(super) fn narx_report(
        &self,
        backend: &dyn Backend,
        prepared: &Prepared,
        lags: &Lags,
        model: (&dyn Predictor, &'static str),
    ) -> Result<(NarxReport, FreeRunTrace), Error> {
        let (report, trace, _) = self.report_with_baselines(backend, prepared, lags, model)?;
        Ok((report, trace))
    }

    /// The ARX and output-error models of the job's lags alone, fitted on its training rows as
    /// every NARX job fits them, with their fits and free runs on its test part (`network` in
    /// the report and trace is ARX's): what `psonn identify` scores its linear candidates by.
    pub fn linear_baselines(&self, backend: &dyn Backend) -> Result<LinearBaselines, Error> {
        let Some(lags) = self.lags else {
            return Err(ConfigError::new("lags", "the linear baselines need lags").into());
        };
        let prepared = self.prepare_series()?;
        let arx = arx_of(&prepared.data)?;
        let (report, trace, oe_weights) =
            self.report_with_baselines(backend, &prepared, &lags, (&arx, "ARX"))?;
        let data = &prepared.data;
        let linear = TrainJob {
            layers: vec![data.inputs.len(), data.outputs.len()],
            output: OutputActivation::Linear,
            gain: 1.0,
            model: ModelKind::Net,
            ..self.clone()
        };
        let named = |method: &str, weights: Vec<f32>| Model {
            method: method.to_string(),
            ..linear.model(data, weights)
        };
        Ok(LinearBaselines {
            report,
            trace,
            arx: named("arx", arx.as_weights()),
            oe: named("oe", oe_weights),
        })
    }

    /// [`TrainJob::narx_report`] and the output-error model's weights.
    fn report_with_baselines(
        &self,
        backend: &dyn Backend,
        prepared: &Prepared,
        lags: &Lags,
        (model, label): (&dyn Predictor, &'static str),
    ) -> Result<(NarxReport, FreeRunTrace, Vec<f32>), Error> {
        let Prepared {
            data,
            table,
            series,
            test_table,
            ..
        } = prepared;
        // A separate test record is simulated on its own, from its own first measured outputs,
        // and scored whole; otherwise the record runs from its start and its test rows score.
        let (table, records, score) = match test_table {
            Some(test) => (
                test,
                one_record(test.rows()),
                vec![true; test.rows() - lags.start()],
            ),
            None => {
                let is_train = crate::data::dataset::split_rows(series, prepared.split)?;
                let score = is_train.iter().map(|t| !t).collect();
                (table, prepared.records.clone(), score)
            }
        };
        let arx = arx_of(data)?;
        let (oe_layout, oe_weights) = self.output_error(backend, prepared, &arx)?;
        let oe = NetPredictor {
            layout: &oe_layout,
            weights: &oe_weights,
        };
        let series = narx::Series {
            table,
            spec: &self.spec,
            lags,
            inputs: &data.inputs,
            outputs: &data.outputs,
        };
        let net_runs = RecordPredictions::of(model, &series, &records);
        let arx_runs = RecordPredictions::of(&arx, &series, &records);
        let oe_runs = RecordPredictions::of(&oe, &series, &records);
        let scored: Vec<usize> = (0..score.len()).filter(|&k| score[k]).collect();
        let trace = FreeRunTrace {
            outputs: self.spec.outputs.clone(),
            steps: scored.iter().map(|&k| net_runs.rows[k]).collect(),
            measured: scored.iter().map(|&k| net_runs.truth[k].clone()).collect(),
            network: scored.iter().map(|&k| net_runs.free[k].clone()).collect(),
            arx: scored.iter().map(|&k| arx_runs.free[k].clone()).collect(),
            oe: scored.iter().map(|&k| oe_runs.free[k].clone()).collect(),
            model: label,
        };
        Ok((
            NarxReport {
                lags: *lags,
                network: net_runs.score(&data.outputs, &score),
                arx: arx_runs.score(&data.outputs, &score),
                oe: oe_runs.score(&data.outputs, &score),
            },
            trace,
            oe_weights,
        ))
    }

    /// The simulation error over the training rows' windows, for `--fit simulation`.
    pub(super) fn simulation_objective(
        &self,
        prepared: &Prepared,
    ) -> Result<Option<SimulationObjective>, Error> {
        let (data, layout) = (&prepared.data, &prepared.layout);
        if self.model.has_linear_path() {
            return Ok(Some(self.linear_path_objective(prepared)?));
        }
        let Fit::Simulation { horizon } = self.fit else {
            return Ok(None);
        };
        let objective = self.simulation_of(prepared, layout, horizon)?;
        if self.init_from_arx {
            return Ok(Some(objective.around(arx_of(data)?.as_network(layout))));
        }
        Ok(Some(match self.warm_start(data)? {
            Some(weights) => objective.around(weights),
            None => objective,
        }))
    }

    /// The weights of `--init-from`'s model, checked against this job: the same layers, and the
    /// same columns with the same ranges (`None` without `--init-from`). [`TrainJob::prepare`]
    /// runs it too, so a start model that does not fit is refused before the job runs.
    pub(super) fn warm_start(&self, data: &Dataset) -> Result<Option<Vec<f32>>, Error> {
        let Some(path) = &self.init_from else {
            return Ok(None);
        };
        let (model, _) = Model::load(path)?;
        // Ranges read back from JSON may differ in the last digit: the same to 1e-12.
        let same = |a: &[Column], b: &[Column]| {
            let close = |x: f64, y: f64| (x - y).abs() <= 1e-12 * x.abs().max(y.abs()).max(1.0);
            a.len() == b.len()
                && a.iter().zip(b).all(|(a, b)| {
                    a.name == b.name
                        && close(a.range.min, b.range.min)
                        && close(a.range.max, b.range.max)
                })
        };
        let columns = |c: &[Column]| {
            c.iter()
                .map(|c| format!("{} [{}, {}]", c.name, c.range.min, c.range.max))
                .collect::<Vec<_>>()
                .join(", ")
        };
        let differs = if model.layers != self.layers {
            Some(format!(
                "layers {:?}, this job's {:?}",
                model.layers, self.layers
            ))
        } else if !same(&model.inputs, &data.inputs) {
            Some(format!(
                "inputs {}, this job's {}",
                columns(&model.inputs),
                columns(&data.inputs)
            ))
        } else if !same(&model.outputs, &data.outputs) {
            Some(format!(
                "outputs {}, this job's {}",
                columns(&model.outputs),
                columns(&data.outputs)
            ))
        } else {
            None
        };
        if let Some(differs) = differs {
            return Err(ConfigError::new(
                "init-from",
                format!(
                    "{} does not fit this job: its {differs}; train the start model on the same data and ranges",
                    path.display()
                ),
            )
            .into());
        }
        Ok(Some(model.weights))
    }

    /// The objective of a NARX network beside a linear path (`--model narx-linear`): the
    /// simulation error over the training windows (`--fit one-step`: windows of one step, the
    /// one-step error), particles offsets from the ARX model's start: the linear path at ARX's
    /// coefficients, the network's output neurons at zero but their thresholds at minus ARX's
    /// constants (d = Σ w h − θ), its hidden layers uniform in ±1 from the seed. The first
    /// particle at the origin is the ARX model.
    fn linear_path_objective(&self, prepared: &Prepared) -> Result<SimulationObjective, Error> {
        use rand::{Rng, SeedableRng};
        let (data, layout) = (&prepared.data, &prepared.layout);
        let horizon = match self.fit {
            Fit::OneStep => Some(1),
            Fit::Simulation { horizon } => horizon,
        };
        let arx = arx_of(data)?;
        let (n_in, n_out) = (layout.inputs(), layout.outputs());
        let mut origin = vec![0.0f32; layout.params() + n_in * n_out];
        let last = layout.layers.len() - 2;
        let output_layer = layout.layer_offset(last);
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(self.seed ^ 0x4e41_5258_4c49_4e00);
        for w in &mut origin[..output_layer] {
            *w = rng.random_range(-1.0..1.0);
        }
        let fan_in = layout.layers[last];
        for k in 0..n_out {
            origin[output_layer + k * (fan_in + 1) + fan_in] = -arx.theta[(n_in, k)] as f32;
            for i in 0..n_in {
                origin[layout.params() + k * n_in + i] = arx.theta[(i, k)] as f32;
            }
        }
        Ok(self
            .simulation_of(prepared, layout, horizon)?
            .with_linear_path(origin))
    }

    /// The output-error baseline: ARX's coefficients refined by PSO on the simulation error over
    /// the training windows (the job's horizon under `--fit simulation`, else whole segments):
    /// Clerc–Kennedy constriction, [`OE_SWARM`] particles and iterations, starting within
    /// ±[`OE_SPREAD`] of ARX, the job's seed, on the CPU backend (deterministic, and a small
    /// problem). Returns the linear network and its weights.
    pub(super) fn output_error(
        &self,
        backend: &dyn Backend,
        prepared: &Prepared,
        arx: &Arx,
    ) -> Result<(MlpLayout, Vec<f32>), Error> {
        let data = &prepared.data;
        let layout = net::layout(
            &[data.inputs.len(), data.outputs.len()],
            1.0,
            OutputActivation::Linear,
        )?;
        let horizon = match self.fit {
            Fit::Simulation { horizon } => horizon,
            Fit::OneStep => None,
        };
        let simulation = self
            .simulation_of(prepared, &layout, horizon)?
            .around(arx.as_weights());
        let chi = crate::optim::pso::constriction_factor(2.05, 2.05);
        let cfg = PsoConfig {
            particles: OE_SWARM.0,
            iterations: OE_SWARM.1,
            inertia: crate::optim::VelocityRule::Constriction { chi },
            c1: 2.05,
            c2: 2.05,
            init_range: (-OE_SPREAD, OE_SPREAD),
            ..PsoConfig::default()
        };
        // On the host, with the run's own threads (a service worker's share, `--threads`).
        let swarm = backend.host()?.start_swarm(SwarmJob {
            objective: Objective::simulation(simulation.problem()),
            params: cfg.swarm_params(self.seed),
            resume: None,
        })?;
        // Through the driver, so a stopped job stops here too.
        let driver = Driver::new(
            Schedule::every(cfg.iterations, Self::REPORT_EVERY),
            &self.control.stop,
        );
        let (ended, _, state) = driver.run_swarm(swarm, &mut |_: super::Progress| {}, None)?;
        if !ended.is_finished() {
            return Err(Error::Stopped);
        }
        let weights = simulation.weights_of(state.gbest_position(layout.params()));
        Ok((layout, weights))
    }

    /// A NARX simulation objective of `layout` over the training windows of `horizon` steps.
    pub(super) fn simulation_of(
        &self,
        prepared: &Prepared,
        layout: &MlpLayout,
        horizon: Option<usize>,
    ) -> Result<SimulationObjective, Error> {
        let Some(lags) = self.lags else {
            return Err(ConfigError::new("fit", "a simulation needs ⟨lags⟩").into());
        };
        let train = self.training_rows(prepared)?;
        self.simulation_over(
            prepared,
            layout,
            lags,
            simulation::windows(&train, lags.start(), horizon),
        )
    }

    /// Which rows of the training record train: the rows of the lagged series each record's
    /// time steps from `lags.start()` on; with a separate test record, every training record
    /// whole. A record's first steps never train, so no window reaches across a record
    /// boundary.
    pub(super) fn training_rows(&self, prepared: &Prepared) -> Result<Vec<bool>, Error> {
        let Prepared {
            table,
            records,
            series,
            test_table,
            ..
        } = prepared;
        let start = self.lags.map_or(0, |l| l.start());
        let mut train = vec![false; table.rows()];
        if test_table.is_some() {
            for r in records {
                train[(r.start + start).min(r.end)..r.end].fill(true);
            }
        } else {
            let lagged_train = crate::data::dataset::split_rows(series, prepared.split)?;
            let mut lagged = lagged_train.iter();
            for r in records {
                for (t, &is_train) in train[r.start + start..r.end].iter_mut().zip(&mut lagged) {
                    *t = is_train;
                }
            }
        }
        if !train.contains(&true) {
            let longest = records.iter().map(|r| r.len()).max().unwrap_or(0);
            return Err(crate::error::DataError::Whole {
                path: table.source.clone(),
                message: format!(
                    "the lags need {} rows of a training record before the first one that trains; the training part's longest record has {longest}",
                    start + 1
                ),
            }
            .into());
        }
        Ok(train)
    }

    /// The simulation error of `layout` over `windows` of the training record.
    fn simulation_over(
        &self,
        prepared: &Prepared,
        layout: &MlpLayout,
        lags: Lags,
        windows: Vec<simulation::Window>,
    ) -> Result<SimulationObjective, Error> {
        let Prepared { data, table, .. } = prepared;
        let column = |name: &str| table.column(name).unwrap_or(&[]);
        let u: Vec<&[f64]> = self.spec.inputs.iter().map(|n| column(n)).collect();
        let y: Vec<&[f64]> = self.spec.outputs.iter().map(|n| column(n)).collect();
        // Each base input's range is its first regressor's (lagged columns keep their base's).
        let inputs: Vec<Column> = (0..u.len())
            .map(|i| data.inputs[i * lags.inputs].clone())
            .collect();
        Ok(SimulationObjective::new(
            layout,
            lags,
            (&u, &inputs),
            (&y, &data.outputs),
            windows,
        ))
    }

    /// The simulation error over the training windows of `horizon` steps, the last `held`
    /// training rows left out (early stopping holds them out): what LM on the simulation error
    /// fits.
    pub(super) fn fitted_simulation(
        &self,
        prepared: &Prepared,
        held: usize,
        horizon: Option<usize>,
    ) -> Result<SimulationObjective, Error> {
        let Some(lags) = self.lags else {
            return Err(ConfigError::new("fit", "a simulation needs ⟨lags⟩").into());
        };
        let mut train = self.training_rows(prepared)?;
        let mut left = held;
        for t in train.iter_mut().rev() {
            if *t && left > 0 {
                *t = false;
                left -= 1;
            }
        }
        let windows = simulation::windows(&train, lags.start(), horizon);
        self.simulation_over(prepared, &prepared.layout, lags, windows)
    }

    /// The simulation error of the last `held` training rows, simulated as one segment from the
    /// measured outputs before it: early stopping's held-out error on a time series whose
    /// training rows are contiguous (`None` otherwise: interleaved rows have no segment).
    pub(super) fn held_out_simulation(
        &self,
        prepared: &Prepared,
        held: usize,
    ) -> Result<Option<SimulationObjective>, Error> {
        let Some(lags) = self.lags else {
            return Ok(None);
        };
        if prepared.test_table.is_none() && prepared.split == crate::data::Split::Interleaved {
            return Ok(None);
        }
        let train = self.training_rows(prepared)?;
        let mut kept = 0;
        let mut held_rows = vec![false; train.len()];
        for (t, h) in train.iter().zip(held_rows.iter_mut()).rev() {
            if *t && kept < held {
                *h = true;
                kept += 1;
            }
        }
        let windows = simulation::windows(&held_rows, lags.start(), None);
        Ok(Some(self.simulation_over(
            prepared,
            &prepared.layout,
            lags,
            windows,
        )?))
    }
}
