//! A trained network with its normalisation: what `model.json` holds and `predict` uses.

use std::collections::BTreeMap;
use std::path::Path;

use serde::{Deserialize, Serialize};

use crate::data::dataset::normalise_rows;
use crate::data::{Column, DatasetSpec, Range, Split, Table};
use crate::error::{ConfigError, DataError, ModelError};
use crate::identification::model_kind::ModelKind;
use crate::identification::narx::{Evaluation, NetPredictor, RecordPredictions, Series};
use crate::identification::saturation::{self, OutputLimit};
use crate::identification::state_space::{StateSpacePredictor, StateSpaceSpec};
use crate::net::{self, MlpLayout};

/// The `format` tag of model files this build reads and writes.
pub const MODEL_FORMAT: &str = "psonn-model/1";

/// A trained network, its columns and their ranges, so predictions come back in physical units.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Model {
    /// Always [`MODEL_FORMAT`].
    pub format: String,
    /// The method that fitted it: `pso`, `bp`, `lm` or `pso-lm` (`arx`, `oe` for the linear
    /// baselines psonn writes beside a NARX fit).
    pub method: String,
    /// Neurons per layer, inputs first.
    pub layers: Vec<usize>,
    /// Sigmoid gain λ.
    pub gain: f32,
    /// `linear` or `sigmoid`.
    pub output_activation: String,
    /// `exact` or `fast`: the arithmetic the model was trained with, and predicts with (absent
    /// in older files: exact).
    #[serde(default = "net::default_numerics_name")]
    pub numerics: String,
    /// Input columns and ranges.
    pub inputs: Vec<Column>,
    /// Output columns and ranges.
    pub outputs: Vec<Column>,
    /// Parameters in the particle order (see [`MlpLayout`]).
    pub weights: Vec<f32>,
    /// For a NARX model: its lags and the series' input columns (`inputs` then holds the
    /// regressors).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub narx: Option<NarxSpec>,
    /// For a neural state-space model (`--model ss`): its structure; `weights` then holds its
    /// parameters (A, B, C, E, f, g) and `layers` the regressors, f's and g's hidden neurons
    /// and the outputs.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub state_space: Option<StateSpaceSpec>,
    /// A NARX network with a linear path beside it (`--model narx-linear`): `weights` ends with
    /// per output one coefficient a regressor.
    #[serde(default, skip_serializing_if = "std::ops::Not::not")]
    pub linear_path: bool,
    /// Where outputs saturate (psonn identify's, from the estimation part): a simulated or
    /// predicted output is held there.
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub output_limits: Vec<OutputLimit>,
}

/// The time-series side of a NARX model.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct NarxSpec {
    /// The lags.
    pub lags: crate::identification::narx::Lags,
    /// Input columns of the recorded series.
    pub inputs: Vec<String>,
}

/// Why a model's contents do not make a model (its settings, its weights or its columns).
#[derive(Debug, thiserror::Error)]
pub enum ModelFault {
    /// A setting (layers, activation, numerics, lags) is not one psonn knows.
    #[error("{0}")]
    Settings(#[from] ConfigError),
    /// The weights do not fill the structure.
    #[error("{weights} weights for a {params}-parameter {kind}")]
    WeightCount {
        /// Weights in the file.
        weights: usize,
        /// Parameters of the structure.
        params: usize,
        /// What the structure is ([`ModelKind::noun`]).
        kind: &'static str,
    },
    /// The named columns do not match the layers.
    #[error("{inputs} input and {outputs} output columns for layers {layers:?}")]
    Columns {
        /// Input columns.
        inputs: usize,
        /// Output columns.
        outputs: usize,
        /// The layers.
        layers: Vec<usize>,
    },
    /// A weight is NaN or infinite.
    #[error("weight {0} is not finite")]
    NotFinite(f32),
    /// A state-space model without the encoder's lags.
    #[error("a state-space model needs its \"narx\" lags")]
    NoLags,
}

impl Model {
    /// The network layout, validated.
    pub fn layout(&self) -> Result<MlpLayout, ModelFault> {
        let output = net::parse_output_activation(&self.output_activation)?;
        let numerics = net::parse_numerics(&self.numerics)?;
        let layout = net::layout(&self.layers, self.gain, output)?.with_numerics(numerics);
        let kind = self.kind();
        let params = match (kind, self.state_space_layout()) {
            (_, Some(ss)) => ss?.params(),
            (ModelKind::NarxLinear, None) => layout.params() + layout.inputs() * layout.outputs(),
            (_, None) => layout.params(),
        };
        if self.weights.len() != params {
            return Err(ModelFault::WeightCount {
                weights: self.weights.len(),
                params,
                kind: kind.noun(),
            });
        }
        if self.inputs.len() != layout.inputs() || self.outputs.len() != layout.outputs() {
            return Err(ModelFault::Columns {
                inputs: self.inputs.len(),
                outputs: self.outputs.len(),
                layers: self.layers.clone(),
            });
        }
        if let Some(&w) = self.weights.iter().find(|w| !w.is_finite()) {
            return Err(ModelFault::NotFinite(w));
        }
        Ok(layout)
    }

    /// What the file holds: a network, one beside a linear path, or a state-space model.
    pub fn kind(&self) -> ModelKind {
        ModelKind::from_record(self.state_space, self.linear_path)
    }

    /// A state-space model's layout (`None` for a network).
    pub fn state_space_layout(
        &self,
    ) -> Option<Result<psonn_fallback::ss_sim::StateSpaceLayout, ModelFault>> {
        let ss = self.state_space?;
        Some(match &self.narx {
            None => Err(ModelFault::NoLags),
            Some(narx) => ss
                .layout(
                    &narx.lags,
                    (narx.inputs.len(), self.outputs.len()),
                    self.gain,
                )
                .map_err(ModelFault::from),
        })
    }

    /// Reads and checks a model file.
    pub fn load(path: &Path) -> Result<(Self, MlpLayout), ModelError> {
        let invalid = |reason: String| ModelError::Invalid {
            path: path.to_path_buf(),
            reason,
        };
        let text = std::fs::read_to_string(path).map_err(|e| invalid(e.to_string()))?;
        let model: Model = serde_json::from_str(&text).map_err(|e| invalid(e.to_string()))?;
        if model.format != MODEL_FORMAT {
            return Err(invalid(format!(
                "format '{}', expected '{MODEL_FORMAT}'",
                model.format
            )));
        }
        let layout = model.layout().map_err(|e| invalid(e.to_string()))?;
        Ok((model, layout))
    }

    /// Outputs in physical units for every row of `table` (rows × outputs, row-major).
    pub fn predict(&self, layout: &MlpLayout, table: &Table) -> Vec<f64> {
        let x = normalise_rows(table, &self.inputs);
        let y = vec![0.0; table.rows() * layout.outputs()];
        let blocks = psonn_fallback::SampleBlocks::new(layout.inputs(), layout.outputs(), &x, &y);
        let out = psonn_fallback::mlp_eval::predict(layout, &self.weights, &blocks);
        out.chunks_exact(layout.outputs())
            .flat_map(|row| {
                row.iter()
                    .zip(&self.outputs)
                    .map(|(&v, c)| c.range.denormalise(v as f64))
            })
            .collect()
    }

    /// A NARX model over a whole record `table` (its series inputs and measured outputs, rows in
    /// time order): the one-step-ahead predictions and the free run from the first step with
    /// every regressor, held inside [`Model::output_limits`], and their fits. `None` for a
    /// static model.
    pub fn simulate(
        &self,
        layout: &MlpLayout,
        table: &Table,
    ) -> Result<Option<(RecordPredictions, Evaluation)>, DataError> {
        let Some(narx) = &self.narx else {
            return Ok(None);
        };
        let start = narx.lags.start();
        if table.rows() <= start {
            return Err(DataError::Whole {
                path: table.source.clone(),
                message: format!(
                    "{} rows; the model's lags need more than {start}",
                    table.rows()
                ),
            });
        }
        let spec = self
            .series_spec()
            .unwrap_or_else(|| unreachable!("a NARX model"));
        let net = NetPredictor {
            layout,
            weights: &self.weights,
        };
        let ss = match self.state_space_layout() {
            Some(ss) => Some(ss.map_err(|e| DataError::Whole {
                path: table.source.clone(),
                message: e.to_string(),
            })?),
            None => None,
        };
        let state_space = ss.as_ref().map(|layout| StateSpacePredictor {
            layout,
            weights: &self.weights,
        });
        let model: &dyn crate::identification::narx::Predictor = match &state_space {
            Some(ss) => ss,
            None => &net,
        };
        let series = Series {
            table,
            spec: &spec,
            lags: &narx.lags,
            inputs: &self.inputs,
            outputs: &self.outputs,
        };
        let mut runs = RecordPredictions::of_whole(model, &series);
        saturation::hold(&self.output_limits, &self.outputs, &mut runs.one);
        saturation::hold(&self.output_limits, &self.outputs, &mut runs.free);
        let fits = runs.score(&self.outputs, &vec![true; table.rows() - start]);
        Ok(Some((runs, fits)))
    }

    /// The range each of the record's columns was fitted on (its normalisation range): a
    /// static model's inputs and outputs; a NARX model's series, each input's range read from
    /// its regressors (every lag of a column shares the column's range).
    pub fn fitted_ranges(&self) -> BTreeMap<String, Range> {
        let mut ranges: BTreeMap<String, Range> = self
            .outputs
            .iter()
            .map(|c| (c.name.clone(), c.range))
            .collect();
        let base: BTreeMap<String, String> = match &self.narx {
            Some(narx) => {
                let outputs: Vec<String> = self.outputs.iter().map(|c| c.name.clone()).collect();
                narx.lags
                    .regressors(&narx.inputs, &outputs)
                    .into_iter()
                    .map(|(regressor, column, _)| (regressor, column))
                    .collect()
            }
            None => BTreeMap::new(),
        };
        for c in &self.inputs {
            let column = base.get(&c.name).unwrap_or(&c.name);
            ranges.entry(column.clone()).or_insert(c.range);
        }
        ranges
    }

    /// A NARX model's recorded series: its input columns and its outputs (`None` for a static
    /// model, whose columns are [`Model::inputs`] and [`Model::outputs`]).
    pub fn series_spec(&self) -> Option<DatasetSpec> {
        self.narx.as_ref().map(|narx| DatasetSpec {
            inputs: narx.inputs.clone(),
            outputs: self.outputs.iter().map(|c| c.name.clone()).collect(),
            ranges: Default::default(),
            split: Split::Interleaved,
        })
    }
}
