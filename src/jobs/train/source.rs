//! Where a job's samples come from: a built-in data set, a CSV file or a table in memory.

use std::path::PathBuf;
use std::sync::Arc;

use crate::data::{DatasetSpec, Table};
use crate::error::{ConfigError, DataError, Error};
use crate::plants::hydraulic::datasets::Builtin;

/// Where the samples come from.
#[derive(Clone, Debug, PartialEq)]
pub enum DataSource {
    /// A built-in data set ([`Builtin`]).
    Builtin(Builtin),
    /// A CSV file with a header.
    Csv {
        /// Where it is.
        path: PathBuf,
        /// What summaries and messages call it (by default the path).
        name: String,
    },
    /// A table held in memory (the Python package's arrays), named by its `source`.
    Memory(Arc<Table>),
}

impl DataSource {
    /// The CSV file at `path`, named by its path.
    pub fn csv(path: PathBuf) -> Self {
        let name = path.display().to_string();
        Self::Csv { path, name }
    }

    /// The CSV file at `path`, named `name` in summaries and messages (else by its path).
    pub fn csv_named(path: PathBuf, name: Option<&str>) -> Self {
        match name {
            Some(name) => Self::Csv {
                path,
                name: name.to_string(),
            },
            None => Self::csv(path),
        }
    }

    /// As [`DataSource::load`] with the numeric record column `column`, and the records.
    pub fn load_records(
        &self,
        spec: &DatasetSpec,
        column: &str,
    ) -> Result<(Table, Vec<std::ops::Range<usize>>), Error> {
        if matches!(self, DataSource::Builtin(_)) {
            return Err(ConfigError::new(
                "record",
                "the built-in data sets are one record each; ⟨record⟩ is for CSV files",
            )
            .into());
        }
        let table = self.read(spec, Some(column))?;
        let records = table.records(column)?;
        Ok((table, records))
    }

    /// Reads the columns `spec` needs.
    pub fn load(&self, spec: &DatasetSpec) -> Result<Table, Error> {
        self.read(spec, None)
    }

    /// The columns `spec` needs, and the numeric column `extra` of a CSV file.
    fn read(&self, spec: &DatasetSpec, extra: Option<&str>) -> Result<Table, Error> {
        Ok(match self {
            DataSource::Builtin(b) => b.table(),
            DataSource::Memory(table) => {
                let mut numeric = spec.numeric_columns();
                numeric.extend(extra.map(str::to_string));
                if let Some(label) = spec.label_column() {
                    return Err(ConfigError::new(
                        "split",
                        format!(
                            "column needs a '{label}' column, which arrays do not carry; pass the test part separately"
                        ),
                    )
                    .into());
                }
                table.select(&numeric)?
            }
            DataSource::Csv { path, name } => {
                let file = std::fs::File::open(path).map_err(|source| DataError::Io {
                    path: PathBuf::from(name),
                    source,
                })?;
                let mut numeric = spec.numeric_columns();
                numeric.extend(extra.map(str::to_string));
                Table::from_reader(name, file, &numeric, spec.label_column())?
            }
        })
    }
}
