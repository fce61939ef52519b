//! A table turned into normalised training and test samples.

use std::collections::BTreeMap;

use serde::{Deserialize, Serialize};

use super::normalise::Range;
use super::table::Table;
use crate::error::{ConfigError, DataError, Error};

/// How rows are divided between training and test.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Split {
    /// Even rows (0, 2, 4, …) train, odd rows test: both halves cover the whole trajectory.
    Interleaved,
    /// The first half trains, the second half tests (an odd row goes to training).
    Halves,
    /// A column named `split` says `train` or `test` for each row.
    Column,
}

impl Split {
    /// Parses `interleaved`, `halves` or `column`.
    pub fn parse(text: &str) -> Result<Self, ConfigError> {
        match text {
            "interleaved" => Ok(Split::Interleaved),
            "halves" => Ok(Split::Halves),
            "column" => Ok(Split::Column),
            other => Err(ConfigError::new(
                "split",
                format!("expected interleaved, halves or column, got '{other}'"),
            )),
        }
    }
}

/// Name of the label column for [`Split::Column`].
pub const SPLIT_COLUMN: &str = "split";

/// Which columns a job uses and how it normalises and splits them.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct DatasetSpec {
    /// Network input columns.
    pub inputs: Vec<String>,
    /// Network output (target) columns.
    pub outputs: Vec<String>,
    /// Fixed ranges per column; columns without one take the training data's min and max.
    pub ranges: BTreeMap<String, Range>,
    /// The train/test split.
    pub split: Split,
}

impl DatasetSpec {
    /// The label column this spec needs, if any.
    pub fn label_column(&self) -> Option<&'static str> {
        (self.split == Split::Column).then_some(SPLIT_COLUMN)
    }

    /// Every numeric column the spec reads.
    pub fn numeric_columns(&self) -> Vec<String> {
        self.inputs.iter().chain(&self.outputs).cloned().collect()
    }

    fn validate(&self) -> Result<(), ConfigError> {
        if self.inputs.is_empty() {
            return Err(ConfigError::new(
                "inputs",
                "at least one input column is needed",
            ));
        }
        if self.outputs.is_empty() {
            return Err(ConfigError::new(
                "outputs",
                "at least one output column is needed",
            ));
        }
        let all = self.numeric_columns();
        for (i, name) in all.iter().enumerate() {
            if all[..i].contains(name) {
                return Err(ConfigError::new(
                    "inputs",
                    format!("column '{name}' is named twice in ⟨inputs⟩/⟨outputs⟩"),
                ));
            }
        }
        if let Some(name) = self.ranges.keys().find(|n| !all.contains(n)) {
            return Err(ConfigError::new(
                "range",
                format!("'{name}' is neither an input nor an output column"),
            ));
        }
        Ok(())
    }
}

/// A column of the network with its normalisation range.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Column {
    /// The CSV column name.
    pub name: String,
    /// The range mapped onto [0, 1].
    pub range: Range,
}

/// Normalised samples, sample-major: `x` is samples × inputs, `y` samples × outputs.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct Samples {
    /// Inputs, normalised.
    pub x: Vec<f32>,
    /// Targets, normalised.
    pub y: Vec<f32>,
    /// Number of samples.
    pub len: usize,
}

/// A data set ready for training: columns with ranges, and the normalised split.
#[derive(Clone, Debug, PartialEq)]
pub struct Dataset {
    /// Where the data came from.
    pub source: String,
    /// Input columns.
    pub inputs: Vec<Column>,
    /// Output columns.
    pub outputs: Vec<Column>,
    /// The training samples.
    pub train: Samples,
    /// The test samples (may be empty with a `split` column).
    pub test: Samples,
}

impl Dataset {
    /// Builds the normalised split of `table` by `spec`.
    pub fn build(table: &Table, spec: &DatasetSpec) -> Result<Self, Error> {
        spec.validate()?;
        let whole = |message: String| DataError::Whole {
            path: table.source.clone(),
            message,
        };
        if table.rows() < 2 {
            return Err(whole(format!(
                "{} data rows; at least 2 are needed (one to train, one to test)",
                table.rows()
            ))
            .into());
        }
        let is_train = split_rows(table, spec.split)?;
        let n_train = is_train.iter().filter(|&&t| t).count();
        if n_train == 0 {
            return Err(whole("no row is marked for training".into()).into());
        }
        let column = |name: &String| -> Result<Column, Error> {
            let values = table
                .column(name)
                .ok_or_else(|| whole(format!("no column '{name}'")))?;
            let range = match spec.ranges.get(name) {
                Some(r) => *r,
                None => {
                    let train = values
                        .iter()
                        .zip(&is_train)
                        .filter(|(_, &t)| t)
                        .map(|(v, _)| *v);
                    let (lo, hi) = train.fold((f64::INFINITY, f64::NEG_INFINITY), |(lo, hi), v| {
                        (lo.min(v), hi.max(v))
                    });
                    Range::new(lo, hi).map_err(|_| {
                        whole(format!("column '{name}' is constant ({lo}) in the training rows: give its range with ⟨range={name}=MIN:MAX⟩"))
                    })?
                }
            };
            Ok(Column {
                name: name.clone(),
                range,
            })
        };
        let inputs: Vec<Column> = spec.inputs.iter().map(column).collect::<Result<_, _>>()?;
        let outputs: Vec<Column> = spec.outputs.iter().map(column).collect::<Result<_, _>>()?;
        let gather = |train: bool| -> Samples {
            let rows: Vec<usize> = (0..table.rows())
                .filter(|&r| is_train[r] == train)
                .collect();
            let pick = |cols: &[Column]| -> Vec<f32> {
                let data: Vec<&[f64]> = cols
                    .iter()
                    .map(|c| table.column(&c.name).unwrap_or(&[]))
                    .collect();
                rows.iter()
                    .flat_map(|&r| {
                        cols.iter()
                            .zip(&data)
                            .map(move |(c, d)| c.range.normalise(d[r]) as f32)
                    })
                    .collect()
            };
            Samples {
                x: pick(&inputs),
                y: pick(&outputs),
                len: rows.len(),
            }
        };
        Ok(Self {
            source: table.source.clone(),
            train: gather(true),
            test: gather(false),
            inputs,
            outputs,
        })
    }
}

/// Normalised values of `cols` for every row of `table`, sample-major.
pub fn normalise_rows(table: &Table, cols: &[Column]) -> Vec<f32> {
    let data: Vec<&[f64]> = cols
        .iter()
        .map(|c| table.column(&c.name).unwrap_or(&[]))
        .collect();
    (0..table.rows())
        .flat_map(|r| {
            cols.iter()
                .zip(&data)
                .map(move |(c, d)| c.range.normalise(d[r]) as f32)
        })
        .collect()
}

/// Which rows of `table` train (true) and test (false) under `split`.
pub fn split_rows(table: &Table, split: Split) -> Result<Vec<bool>, DataError> {
    let n = table.rows();
    Ok(match split {
        Split::Interleaved => (0..n).map(|r| r % 2 == 0).collect(),
        Split::Halves => (0..n).map(|r| r < n.div_ceil(2)).collect(),
        Split::Column => {
            let labels = table.labels.as_ref().ok_or_else(|| DataError::Whole {
                path: table.source.clone(),
                message: format!("⟨split=column⟩ needs a column named '{SPLIT_COLUMN}'"),
            })?;
            labels
                .iter()
                .zip(&table.lines)
                .map(|(l, &line)| match l.to_ascii_lowercase().as_str() {
                    "train" => Ok(true),
                    "test" => Ok(false),
                    other => Err(DataError::At {
                        path: table.source.clone(),
                        line,
                        column: None,
                        message: format!(
                            "column '{SPLIT_COLUMN}': expected train or test, got '{other}'"
                        ),
                    }),
                })
                .collect::<Result<_, _>>()?
        }
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    fn spec(split: Split) -> DatasetSpec {
        DatasetSpec {
            inputs: vec!["a".into()],
            outputs: vec!["b".into()],
            ranges: BTreeMap::new(),
            split,
        }
    }

    fn table(text: &str, label: Option<&str>) -> Table {
        Table::from_reader("t.csv", text.as_bytes(), &["a".into(), "b".into()], label).unwrap()
    }

    #[test]
    fn interleaved_split_alternates_rows() {
        let t = table("a,b\n0,0\n1,1\n2,2\n3,3\n4,4\n", None);
        let d = Dataset::build(&t, &spec(Split::Interleaved)).unwrap();
        assert_eq!((d.train.len, d.test.len), (3, 2));
        assert_eq!(d.train.x, vec![0.0, 0.5, 1.0]);
        assert_eq!(d.test.x, vec![0.25, 0.75]);
    }

    #[test]
    fn halves_split_keeps_order() {
        let t = table("a,b\n0,0\n1,1\n2,2\n3,3\n", None);
        let d = Dataset::build(&t, &spec(Split::Halves)).unwrap();
        assert_eq!(d.train.x.len(), 2);
        assert_eq!(d.test.x.len(), 2);
    }

    #[test]
    fn split_column_assigns_rows() {
        let t = table("a,b,split\n0,0,test\n1,1,train\n2,2,train\n", Some("split"));
        let d = Dataset::build(&t, &spec(Split::Column)).unwrap();
        assert_eq!((d.train.len, d.test.len), (2, 1));
        assert_eq!(d.test.x, vec![-1.0]);
    }

    #[test]
    fn a_constant_training_column_asks_for_a_range() {
        let t = table("a,b\n1,0\n1,1\n1,2\n", None);
        let e = Dataset::build(&t, &spec(Split::Interleaved))
            .unwrap_err()
            .to_string();
        assert!(e.contains("--range a=MIN:MAX"), "{e}");
    }
}
