//! What both simulation kernels read besides the positions: a record's normalised input and
//! output series, the windows and the origin positions are offsets from (bindings 2–5 of
//! `series.wgsl`, which `narx_sim.wgsl` and `ss_sim.wgsl` share), uploaded once for every chunk
//! and iteration.

use crate::backend::gpu::GpuBackend;
use crate::error::BackendError;

/// The series, windows and origin on the device.
pub(super) struct SeriesOnDevice {
    u: wgpu::Buffer,
    y: wgpu::Buffer,
    windows: wgpu::Buffer,
    origin: wgpu::Buffer,
}

impl SeriesOnDevice {
    /// Checks each part against the device's binding limit and uploads it (`label` names the
    /// buffers).
    pub(super) fn upload(
        gpu: &GpuBackend,
        label: &str,
        (u, y): (&[Vec<f32>], &[Vec<f32>]),
        windows: &[[u32; 2]],
        origin: &[f32],
    ) -> Result<Self, BackendError> {
        let (u, y) = (u.concat(), y.concat());
        gpu.fits("the input series", (u.len() * 4) as u64)?;
        gpu.fits("the output series", (y.len() * 4) as u64)?;
        gpu.fits("the windows", (windows.len() * 8) as u64)?;
        Ok(Self {
            u: gpu.storage(&format!("{label}-u"), &u),
            y: gpu.storage(&format!("{label}-y"), &y),
            windows: gpu.storage(&format!("{label}-windows"), windows),
            origin: gpu.storage(&format!("{label}-origin"), origin),
        })
    }

    /// Bindings 2–5.
    pub(super) fn bindings(&self) -> [(u32, &wgpu::Buffer); 4] {
        [
            (2, &self.u),
            (3, &self.y),
            (4, &self.windows),
            (5, &self.origin),
        ]
    }
}
