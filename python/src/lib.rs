//! `psonn._psonn`: the Rust half of the `psonn` Python package. It calls the psonn library
//! (never the binary): a training is parsed by the library's own flags ([`psonn::flags`]), so a
//! keyword is refused with the CLI's message, and it runs the same job, giving the same bits.
//! The Python half (`psonn/__init__.py`) turns keywords into flags and checks arrays.

mod backends;
mod bench;
mod errors;
mod identify;
mod model;
mod running;
mod swarm;
mod sweep;
mod table;
mod train;

use pyo3::prelude::*;

/// The extension module.
#[pymodule]
fn _psonn(m: &Bound<'_, PyModule>) -> PyResult<()> {
    m.add_function(wrap_pyfunction!(train::train, m)?)?;
    m.add_function(wrap_pyfunction!(train::flags, m)?)?;
    m.add_function(wrap_pyfunction!(model::load, m)?)?;
    m.add_function(wrap_pyfunction!(sweep::sweep, m)?)?;
    m.add_function(wrap_pyfunction!(identify::identify, m)?)?;
    m.add_function(wrap_pyfunction!(bench::bench, m)?)?;
    m.add_function(wrap_pyfunction!(backends::backends, m)?)?;
    m.add_class::<train::Run>()?;
    m.add_class::<model::Model>()?;
    m.add_class::<swarm::Swarm>()?;
    m.add("__version__", env!("CARGO_PKG_VERSION"))?;
    Ok(())
}
