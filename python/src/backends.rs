//! `psonn.backends()`: what this machine can run swarms on, and how each agrees with the CPU.

use pyo3::prelude::*;

use psonn::backend::cpu::CpuBackend;
use psonn::backend::gpu::adapters;
use psonn::backend::{self, Backend, BackendOptions};

use crate::errors::IntoPy;

/// JSON text: `cpu` (the CPU backend, the reference), `adapters` (every GPU adapter wgpu sees,
/// best first, with its agreement class) and `gpu` (the adapter `backend="gpu"` takes, opened,
/// or why there is none).
#[pyfunction]
pub fn backends(py: Python<'_>) -> PyResult<String> {
    let options = BackendOptions::default();
    let (cpu, listed, gpu) = py.detach(|| {
        let cpu = CpuBackend::new(0).map(|b| b.info());
        let gpu = backend::open_gpu(&options, false).map(|g| g.info());
        (cpu, adapters(), gpu)
    });
    let gpu = match gpu {
        Ok(info) => serde_json::to_value(info),
        Err(e) => Ok(serde_json::json!({ "available": false, "reason": e.to_string() })),
    };
    let all = serde_json::json!({
        "cpu": serde_json::to_value(cpu.py()?).unwrap_or_default(),
        "adapters": serde_json::to_value(listed).unwrap_or_default(),
        "gpu": gpu.unwrap_or_default(),
    });
    Ok(all.to_string())
}
