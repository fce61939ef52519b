//! `psonn.load` and the `Model` a run carries: `model.json`'s network with its columns and
//! ranges; predictions in physical units; a NARX model's one-step and free-run simulation.

use std::path::PathBuf;

use numpy::{PyArray1, PyArray2, PyArrayMethods, PyReadonlyArray2, PyUntypedArrayMethods};
use pyo3::exceptions::PyValueError;
use pyo3::prelude::*;

use psonn::identification::model::Model as Network;
use psonn::net::MlpLayout;

use crate::errors::IntoPy;
use crate::table::table;

/// A NARX record's one-step predictions, free run and fits (JSON).
type Simulated<'py> = (Bound<'py, PyArray2<f64>>, Bound<'py, PyArray2<f64>>, String);

/// A trained network: its layout, weights, columns and their ranges.
#[pyclass(module = "psonn._psonn", frozen)]
#[derive(Clone)]
pub struct Model {
    network: Network,
    layout: MlpLayout,
}

impl Model {
    /// `network` checked (`what` names it in the error).
    pub fn new(network: Network, what: &str) -> PyResult<Self> {
        let layout = network
            .layout()
            .map_err(|reason| PyValueError::new_err(format!("{what}: {reason}")))?;
        Ok(Self { network, layout })
    }

    /// Refuses `x` unless it has one column per name in `names`.
    fn check_columns(
        argument: &str,
        x: &PyReadonlyArray2<'_, f64>,
        names: &[String],
    ) -> PyResult<()> {
        let columns = x.shape()[1];
        if columns != names.len() {
            return Err(PyValueError::new_err(format!(
                "{argument}: {columns} columns, the model takes {} ({})",
                names.len(),
                names.join(", ")
            )));
        }
        Ok(())
    }
}

/// Reads and checks a `model.json` written by `psonn train` or `Run.save`.
#[pyfunction]
pub fn load(path: PathBuf) -> PyResult<Model> {
    let (network, layout) = Network::load(&path).py()?;
    Ok(Model { network, layout })
}

#[pymethods]
impl Model {
    /// Outputs in physical units for the rows of `x` (rows × inputs), as `psonn predict`.
    pub fn predict<'py>(
        &self,
        py: Python<'py>,
        x: PyReadonlyArray2<'py, f64>,
    ) -> PyResult<Bound<'py, PyArray2<f64>>> {
        if self.network.narx.is_some() {
            return Err(PyValueError::new_err(
                "a NARX model predicts from its own past: use simulate(u, y)",
            ));
        }
        let names: Vec<String> = self.network.inputs.iter().map(|c| c.name.clone()).collect();
        Self::check_columns("x", &x, &names)?;
        let rows = x.shape()[0];
        let data = table("x", &[(names, x)])?;
        let predicted = py.detach(|| self.network.predict(&self.layout, &data));
        PyArray1::from_vec(py, predicted).reshape([rows, self.layout.outputs()])
    }

    /// A NARX model over a record: `u` (rows × series inputs) and the measured `y` (rows ×
    /// outputs), rows in time order. Returns (one_step, free_run, fits): the predictions from the
    /// first row with every regressor on, and summary.json's fits of both as JSON text.
    fn simulate<'py>(
        &self,
        py: Python<'py>,
        u: PyReadonlyArray2<'py, f64>,
        y: PyReadonlyArray2<'py, f64>,
    ) -> PyResult<Simulated<'py>> {
        let Some(spec) = self.network.series_spec() else {
            return Err(PyValueError::new_err(
                "a static model has no past to simulate from: use predict(x)",
            ));
        };
        Self::check_columns("u", &u, &spec.inputs)?;
        Self::check_columns("y", &y, &spec.outputs)?;
        if u.shape()[0] != y.shape()[0] {
            return Err(PyValueError::new_err(format!(
                "u has {} rows, y {}",
                u.shape()[0],
                y.shape()[0]
            )));
        }
        let record = table(
            "u, y",
            &[(spec.inputs.clone(), u), (spec.outputs.clone(), y)],
        )?;
        let (runs, fits) = py
            .detach(|| self.network.simulate(&self.layout, &record))
            .py()?
            .unwrap_or_else(|| unreachable!("a NARX model"));
        let matrix = |rows: &[Vec<f64>]| {
            let n = rows.len();
            PyArray1::from_vec(py, rows.concat()).reshape([n, spec.outputs.len()])
        };
        let fits = psonn::report::output::json(&fits).py()?;
        Ok((matrix(&runs.one)?, matrix(&runs.free)?, fits))
    }

    /// model.json's text.
    #[getter]
    fn json(&self) -> PyResult<String> {
        psonn::report::output::json(&self.network).py()
    }

    /// The parameters in psonn's particle order (float32).
    #[getter]
    fn weights<'py>(&self, py: Python<'py>) -> Bound<'py, PyArray1<f32>> {
        PyArray1::from_slice(py, &self.network.weights)
    }

    /// Layer sizes, inputs first.
    #[getter]
    fn layers(&self) -> Vec<usize> {
        self.network.layers.clone()
    }

    /// Input column names (a NARX model: its regressors).
    #[getter]
    fn inputs(&self) -> Vec<String> {
        self.network.inputs.iter().map(|c| c.name.clone()).collect()
    }

    /// Output column names.
    #[getter]
    fn outputs(&self) -> Vec<String> {
        self.network
            .outputs
            .iter()
            .map(|c| c.name.clone())
            .collect()
    }

    /// Writes `model.json` to `path`.
    fn save(&self, path: PathBuf) -> PyResult<()> {
        let text = psonn::report::output::json(&self.network).py()?;
        psonn::report::output::write_atomic(&path, text.as_bytes()).py()
    }

    fn __repr__(&self) -> String {
        format!(
            "psonn.Model(layers={:?}, method='{}', inputs={:?}, outputs={:?})",
            self.network.layers,
            self.network.method,
            self.inputs(),
            self.outputs()
        )
    }
}
