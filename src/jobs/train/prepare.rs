//! Loading a job's data and checking every setting before any work.

use super::{one_record, Gradient, Prepared, Solver, TrainJob};

use crate::data::{Dataset, DatasetSpec, Split, Table};
use crate::error::{ConfigError, Error};
use crate::identification::model_kind::ModelKind;
use crate::identification::narx::{self};
use crate::identification::simulation::Fit;
use crate::net::{self, MlpLayout, Numerics, OutputActivation};

impl TrainJob {
    /// Loads the data and checks every setting; returns the data set and the network.
    pub fn prepare(&self) -> Result<(Dataset, MlpLayout), Error> {
        let p = self.prepare_series()?;
        // A warm start's model is read now, so one that does not fit this job (another data
        // set's, other layers) is refused before the job runs, not when it starts.
        self.warm_start(&p.data)?;
        Ok((p.data, p.layout))
    }

    /// As [`TrainJob::prepare`], keeping the original series and the lagged spec for NARX.
    pub(super) fn prepare_series(&self) -> Result<Prepared, Error> {
        let layout = self.validate()?;
        let Some(test_source) = &self.test_source else {
            let (table, records) = match &self.record {
                Some(column) => self.source.load_records(&self.spec, column)?,
                None => {
                    let table = self.source.load(&self.spec)?;
                    let rows = table.rows();
                    (table, one_record(rows))
                }
            };
            // A time series split in halves is cut as a record: each part is lagged from its own
            // samples, so no test sample is a training target or regressor, and the test half
            // is simulated from its own first samples.
            let cut = self.lags.is_some() && self.spec.split == Split::Halves;
            let half = table.rows().div_ceil(2);
            let records = if cut { cut_at(&records, half) } else { records };
            let (series, spec) = match &self.lags {
                Some(l) if self.record.is_none() && !cut => narx::lagged(&table, &self.spec, l)?,
                // Each record lagged on its own (no regressor reaches into another), end to end.
                Some(l) => {
                    let mut parts = Vec::with_capacity(records.len());
                    let mut spec = self.spec.clone();
                    for r in &records {
                        let (mut part, lagged_spec) =
                            narx::lagged(&table.slice(r.clone()), &self.spec, l)?;
                        if cut {
                            let label = if r.start < half { "train" } else { "test" };
                            part.labels = Some(vec![label.to_string(); part.rows()]);
                        }
                        parts.push(part);
                        spec = lagged_spec;
                    }
                    if cut {
                        spec.split = Split::Column;
                    }
                    (Table::concat(&parts), spec)
                }
                None => (table.clone(), self.spec.clone()),
            };
            let data = Dataset::build(&series, &spec)?;
            return Ok(Prepared {
                data,
                layout,
                table,
                records,
                split: spec.split,
                series,
                test_table: None,
            });
        };
        // The training records and the test record: each lagged on its own (no regressor
        // reaches across), then stacked.
        let plain = DatasetSpec {
            split: crate::data::Split::Interleaved,
            ..self.spec.clone()
        };
        let (table, records) = match &self.record {
            Some(column) => self.source.load_records(&plain, column)?,
            None => {
                let table = self.source.load(&plain)?;
                let rows = table.rows();
                (table, one_record(rows))
            }
        };
        let test_table = test_source.load(&plain)?;
        let (train, test, spec) = match &self.lags {
            Some(l) => {
                let mut parts = Vec::with_capacity(records.len());
                let mut spec = plain.clone();
                for r in &records {
                    let (part, lagged_spec) = narx::lagged(&table.slice(r.clone()), &plain, l)?;
                    parts.push(part);
                    spec = lagged_spec;
                }
                (
                    Table::concat(&parts),
                    narx::lagged(&test_table, &plain, l)?.0,
                    spec,
                )
            }
            None => (table.clone(), test_table.clone(), plain),
        };
        let spec = DatasetSpec {
            split: crate::data::Split::Column,
            ..spec
        };
        let series = Table::stacked(&train, &test);
        let data = Dataset::build(&series, &spec)?;
        Ok(Prepared {
            data,
            layout,
            table,
            records,
            split: Split::Column,
            series,
            test_table: Some(test_table),
        })
    }

    /// Checks every setting that needs no data (network, swarm, BP, run control) and returns the
    /// network; cheap, so a caller can refuse a job before it creates a backend.
    pub fn validate(&self) -> Result<MlpLayout, Error> {
        if let Some(l) = &self.lags {
            l.validate()?;
        }
        // A state-space model's checks; its stand-in network has the data's shape, so the
        // checks below that hold for every model pass it.
        let (layout, dims) = match self.model {
            ModelKind::StateSpace(_) => self.validate_state_space()?,
            ModelKind::Net | ModelKind::NarxLinear => {
                let layout =
                    net::layout(&self.layers, self.gain, self.output)?.with_numerics(self.numerics);
                let dims = layout.params();
                (layout, dims)
            }
        };
        let lagged_inputs = match &self.lags {
            Some(l) => l.regressors(&self.spec.inputs, &self.spec.outputs).len(),
            None => self.spec.inputs.len(),
        };
        let (n_in, n_out) = (lagged_inputs, self.spec.outputs.len());
        if layout.inputs() != n_in || layout.outputs() != n_out {
            let what = if self.lags.is_some() {
                "NARX regressors"
            } else {
                "input columns"
            };
            return Err(ConfigError::new(
                "layers",
                format!(
                    "{} has {} inputs and {} outputs but the data give {n_in} {what} and {n_out} output columns",
                    self.layers.iter().map(|n| n.to_string()).collect::<Vec<_>>().join(","),
                    layout.inputs(),
                    layout.outputs()
                ),
            )
            .into());
        }
        let dims = if self.model.has_linear_path() {
            self.validate_linear_path(&layout)?;
            dims + layout.inputs() * layout.outputs()
        } else {
            dims
        };
        self.pso.validate(dims)?;
        match self.method.solver() {
            Solver::Swarm { polished } => {
                self.method.check_rule(&self.pso.inertia)?;
                if polished {
                    self.lm.validate(dims)?;
                    self.polish.validate(self.pso.particles)?;
                }
            }
            Solver::Descent(Gradient::Bp) => self.bp.validate()?,
            Solver::Descent(Gradient::Lm) => self.lm.validate(dims)?,
        }
        if self.lm.weight_decay > 0.0
            && !(self.method.gradient() == Some(Gradient::Lm) && self.fit.is_simulation())
        {
            return Err(ConfigError::new(
                "weight-decay",
                "weight decay is for ⟨method=lm⟩ on a simulation error (⟨model=ss⟩, or ⟨fit=simulation⟩)",
            )
            .into());
        }
        if let Some(es) = self
            .early_stopping
            .as_ref()
            .filter(|_| self.model.state_space().is_none())
        {
            if !self.method.is_gradient() {
                return Err(ConfigError::new(
                    "validation-split",
                    "early stopping is for ⟨method=bp⟩ or lm",
                )
                .into());
            }
            es.validate()?;
        }
        let c = &self.control;
        if self.method.is_gradient()
            && (c.checkpoint_every.is_some() || c.resume.is_some() || c.stop_after.is_some())
        {
            return Err(ConfigError::new(
                "checkpoint-every",
                "checkpoints, ⟨resume⟩ and ⟨stop-after⟩ are for PSO runs",
            )
            .into());
        }
        if self.fit != Fit::OneStep {
            let why = if self.lags.is_none() {
                Some("⟨fit=simulation⟩ needs ⟨lags⟩ (a time series)")
            } else if self.method.gradient() == Some(Gradient::Bp) {
                Some("⟨fit=simulation⟩ is for PSO and LM: BP fits the one-step error")
            } else if self.numerics == Numerics::Fast {
                Some("⟨numerics=fast⟩ is not implemented for ⟨fit=simulation⟩ (its kernels compute exact arithmetic on both backends); use ⟨numerics=exact⟩")
            } else if self.test_source.is_none()
                && self.spec.split == crate::data::Split::Interleaved
            {
                Some("⟨fit=simulation⟩ needs contiguous training rows: ⟨split=halves⟩ or column")
            } else {
                None
            };
            if let Some(why) = why {
                return Err(ConfigError::new("fit", why).into());
            }
        }
        if let Some(column) = &self.record {
            let why = if self.lags.is_none() {
                Some("⟨record⟩ separates the experiments of a time series: it needs ⟨lags⟩")
            } else if self.spec.numeric_columns().contains(column) {
                Some("the record column cannot also be an input or output")
            } else {
                None
            };
            if let Some(why) = why {
                return Err(ConfigError::new("record", why).into());
            }
        }
        if self.init_from.is_some() && self.fit == Fit::OneStep {
            return Err(
                ConfigError::new("init-from", "a warm start is for ⟨fit=simulation⟩").into(),
            );
        }
        if self.init_from_arx {
            let why = if self.fit == Fit::OneStep {
                Some("a warm start is for ⟨fit=simulation⟩".to_string())
            } else if self.init_from.is_some() {
                Some("give ⟨init-from⟩ or ⟨init-from-arx⟩, not both".to_string())
            } else if self.layers.len() != 3
                || self.layers[1] < self.layers[2]
                || self.output != OutputActivation::Linear
            {
                Some(format!(
                    "the ARX start needs one hidden layer at least as wide as the outputs and linear outputs, got {:?}",
                    self.layers
                ))
            } else {
                None
            };
            if let Some(why) = why {
                return Err(ConfigError::new("init-from-arx", why).into());
            }
        }
        if c.checkpoint_every == Some(0) || c.stop_after == Some(0) {
            return Err(ConfigError::new(
                "checkpoint-every",
                "⟨checkpoint-every⟩ and ⟨stop-after⟩ need a positive number of iterations",
            )
            .into());
        }
        if c.stop_after.is_some() && c.checkpoint_dir.is_none() {
            return Err(ConfigError::new("stop-after", "needs a folder for its checkpoint").into());
        }
        Ok(layout)
    }
}

impl TrainJob {
    /// The checks of `--model narx-linear`.
    fn validate_linear_path(&self, layout: &MlpLayout) -> Result<(), Error> {
        let why = if self.lags.is_none() {
            Some(("model", "a linear path is a NARX model's: give ⟨lags⟩"))
        } else if !self.method.is_plain_swarm() {
            Some((
                "method",
                "a linear path beside the network is fitted by a swarm, pso or clpso (bp's and lm's Jacobians are the network's alone)",
            ))
        } else if layout.output != OutputActivation::Linear {
            Some(("output-activation", "a linear path adds to a linear output"))
        } else if self.numerics == Numerics::Fast {
            Some((
                "numerics",
                "a linear path runs in the simulation kernel's exact arithmetic; use ⟨numerics=exact⟩",
            ))
        } else if self.init_from.is_some() || self.init_from_arx {
            Some((
                "init-from",
                "a linear path always starts from the ARX model",
            ))
        } else if self.test_source.is_none() && self.spec.split == Split::Interleaved {
            Some((
                "split",
                "a linear path is fitted through the simulation kernel, on contiguous training rows: ⟨split=halves⟩ or column",
            ))
        } else {
            None
        };
        match why {
            Some((flag, message)) => Err(ConfigError::new(flag, message).into()),
            None => Ok(()),
        }
    }
}

/// `records` with the one that spans row `at` cut there in two.
fn cut_at(records: &[std::ops::Range<usize>], at: usize) -> Vec<std::ops::Range<usize>> {
    records
        .iter()
        .flat_map(|r| {
            if r.start < at && at < r.end {
                vec![r.start..at, at..r.end]
            } else {
                vec![r.clone()]
            }
        })
        .collect()
}
