//! The lag structure of a NARX model and the lagged regressor table it reads.

use serde::{Deserialize, Serialize};

use crate::data::{DatasetSpec, Table};
use crate::error::{ConfigError, DataError, Error};

/// Lag structure of a NARX model.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
pub struct Lags {
    /// Past inputs per input column (n_u).
    pub inputs: usize,
    /// Past outputs per output column (n_y).
    pub outputs: usize,
    /// Input delay n_k (1: the newest input used is u(t−1)).
    pub delay: usize,
}

impl Lags {
    /// Parses `NU,NY` (delay 1) or `NU,NY,NK`.
    pub fn parse(text: &str) -> Result<Self, ConfigError> {
        let bad = || {
            ConfigError::new(
                "lags",
                format!("expected NU,NY or NU,NY,NK such as 2,3, got '{text}'"),
            )
        };
        let v: Vec<usize> = text
            .split(',')
            .map(|s| s.trim().parse().map_err(|_| bad()))
            .collect::<Result<_, _>>()?;
        let lags = match v[..] {
            [inputs, outputs] => Self {
                inputs,
                outputs,
                delay: 1,
            },
            [inputs, outputs, delay] => Self {
                inputs,
                outputs,
                delay,
            },
            _ => return Err(bad()),
        };
        lags.validate()?;
        Ok(lags)
    }

    /// At least one regressor, at most 100 lags each.
    pub fn validate(&self) -> Result<(), ConfigError> {
        if self.inputs + self.outputs == 0 {
            return Err(ConfigError::new(
                "lags",
                "needs at least one past input or output",
            ));
        }
        if self.inputs > 100 || self.outputs > 100 || self.delay > 100 {
            return Err(ConfigError::new(
                "lags",
                format!(
                    "lags and delay must be at most 100, got {} input lags, {} output lags, delay {}",
                    self.inputs, self.outputs, self.delay
                ),
            ));
        }
        Ok(())
    }

    /// First row that has every regressor.
    pub fn start(&self) -> usize {
        self.outputs.max(if self.inputs > 0 {
            self.delay + self.inputs - 1
        } else {
            0
        })
    }

    /// Regressor names in order: `u@t-k` for the inputs, then `y@t-j` for the outputs.
    pub fn regressors(
        &self,
        inputs: &[String],
        outputs: &[String],
    ) -> Vec<(String, String, usize)> {
        let mut r = Vec::new();
        for u in inputs {
            for j in 0..self.inputs {
                let lag = self.delay + j;
                r.push((format!("{u}@t-{lag}"), u.clone(), lag));
            }
        }
        for y in outputs {
            for lag in 1..=self.outputs {
                r.push((format!("{y}@t-{lag}"), y.clone(), lag));
            }
        }
        r
    }
}

/// The regressor table: one row per time step from [`Lags::start`], columns the regressors and
/// the current outputs; and the spec that trains on it (base ranges carried to lagged columns).
pub fn lagged(
    table: &Table,
    spec: &DatasetSpec,
    lags: &Lags,
) -> Result<(Table, DatasetSpec), Error> {
    let start = lags.start();
    if table.rows() < start + 2 {
        return Err(DataError::Whole {
            path: table.source.clone(),
            message: format!(
                "{} rows are too few for lags {},{} (delay {}): at least {} are needed",
                table.rows(),
                lags.inputs,
                lags.outputs,
                lags.delay,
                start + 2
            ),
        }
        .into());
    }
    // A column the table lacks is refused by name (the regressors slice every one).
    if let Some(missing) = spec
        .inputs
        .iter()
        .chain(&spec.outputs)
        .find(|name| table.column(name).is_none())
    {
        return Err(DataError::Whole {
            path: table.source.clone(),
            message: format!(
                "no column '{missing}' (columns: {})",
                table
                    .columns
                    .iter()
                    .map(|(n, _)| n.as_str())
                    .collect::<Vec<_>>()
                    .join(", ")
            ),
        }
        .into());
    }
    let col = |name: &str| table.column(name).unwrap_or(&[]);
    let regs = lags.regressors(&spec.inputs, &spec.outputs);
    let mut columns: Vec<(String, Vec<f64>)> = regs
        .iter()
        .map(|(name, base, lag)| {
            (
                name.clone(),
                col(base)[start - lag..table.rows() - lag].to_vec(),
            )
        })
        .collect();
    for y in &spec.outputs {
        columns.push((y.clone(), col(y)[start..].to_vec()));
    }
    let mut ranges = spec.ranges.clone();
    for (name, base, _) in &regs {
        if let Some(r) = spec.ranges.get(base) {
            ranges.insert(name.clone(), *r);
        }
    }
    ranges.retain(|n, _| regs.iter().any(|(r, _, _)| r == n) || spec.outputs.contains(n));
    let out = Table {
        source: table.source.clone(),
        columns,
        labels: table.labels.as_ref().map(|l| l[start..].to_vec()),
        lines: table.lines[start..].to_vec(),
    };
    let new_spec = DatasetSpec {
        inputs: regs.into_iter().map(|(n, _, _)| n).collect(),
        outputs: spec.outputs.clone(),
        ranges,
        split: spec.split,
    };
    Ok((out, new_spec))
}
