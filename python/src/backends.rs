//! `psonn.backends()`: what this machine can run swarms on, and how each agrees with the CPU.

use pyo3::prelude::*;

use psonn::backend::cpu::CpuBackend;
use psonn::backend::{self, BackendInfo, BackendOptions};

use crate::errors::IntoPy;

/// JSON text of a list: the CPU backend's description, then the GPU adapter `--backend gpu`
/// would take (or why there is none).
#[pyfunction]
pub fn backends(py: Python<'_>) -> PyResult<String> {
    let options = BackendOptions::default();
    let (cpu, gpu) = py.detach(|| {
        let cpu: Result<BackendInfo, psonn::Error> = CpuBackend::new(0)
            .map(|b| psonn::backend::Backend::info(&b))
            .map_err(Into::into);
        let gpu = backend::open_gpu(&options, false).map(|g| psonn::backend::Backend::info(&g));
        (cpu, gpu)
    });
    let mut list = vec![serde_json::to_value(cpu.py()?).unwrap_or_default()];
    list.push(match gpu {
        Ok(info) => serde_json::to_value(info).unwrap_or_default(),
        Err(e) => serde_json::json!({ "kind": "gpu", "available": false, "reason": e.to_string() }),
    });
    Ok(serde_json::Value::Array(list).to_string())
}
