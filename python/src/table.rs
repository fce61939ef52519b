//! Arrays from Python as a psonn table: named columns of float64 (the Python half has checked
//! shapes and finiteness, naming the argument; the library checks again, naming the column).

use std::sync::Arc;

use numpy::PyReadonlyArray2;
use pyo3::prelude::*;

use psonn::data::Table;
use psonn::jobs::train::DataSource;

use crate::errors::IntoPy;

/// Named columns: the names and a C-ordered (rows, columns) float64 array.
pub type Columns<'py> = (Vec<String>, PyReadonlyArray2<'py, f64>);

/// The table of `parts` side by side (inputs, outputs, a record column), named `source`.
pub fn table(source: &str, parts: &[Columns<'_>]) -> PyResult<Table> {
    let mut columns = Vec::new();
    for (names, values) in parts {
        let view = values.as_array();
        for (k, name) in names.iter().enumerate() {
            columns.push((name.clone(), view.column(k).to_vec()));
        }
    }
    Table::from_columns(source, columns).py()
}

/// A data source holding `table`.
pub fn source(table: Table) -> DataSource {
    DataSource::Memory(Arc::new(table))
}
