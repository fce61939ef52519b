//! Buffer creation, read-back and dispatch-grid helpers.

use wgpu::util::DeviceExt;

use super::context::GpuContext;
use crate::error::BackendError;

/// A storage buffer holding `data`.
pub fn storage(ctx: &GpuContext, label: &str, data: &[u8]) -> wgpu::Buffer {
    ctx.device
        .create_buffer_init(&wgpu::util::BufferInitDescriptor {
            label: Some(label),
            contents: data,
            usage: wgpu::BufferUsages::STORAGE
                | wgpu::BufferUsages::COPY_SRC
                | wgpu::BufferUsages::COPY_DST,
        })
}

/// A storage buffer of `bytes` zeros, written only by shaders.
pub fn storage_empty(ctx: &GpuContext, label: &str, bytes: u64) -> wgpu::Buffer {
    ctx.device.create_buffer(&wgpu::BufferDescriptor {
        label: Some(label),
        size: bytes.max(4),
        usage: wgpu::BufferUsages::STORAGE | wgpu::BufferUsages::COPY_SRC,
        mapped_at_creation: false,
    })
}

/// A uniform buffer holding `data`.
pub fn uniform(ctx: &GpuContext, label: &str, data: &[u8]) -> wgpu::Buffer {
    ctx.device
        .create_buffer_init(&wgpu::util::BufferInitDescriptor {
            label: Some(label),
            contents: data,
            usage: wgpu::BufferUsages::UNIFORM | wgpu::BufferUsages::COPY_DST,
        })
}

/// A bind group of `buffers` at bindings 0, 1, … for `pipeline`'s group 0.
pub fn bind(
    ctx: &GpuContext,
    label: &str,
    pipeline: &wgpu::ComputePipeline,
    buffers: &[(u32, &wgpu::Buffer)],
) -> wgpu::BindGroup {
    let entries: Vec<wgpu::BindGroupEntry> = buffers
        .iter()
        .map(|&(binding, b)| wgpu::BindGroupEntry {
            binding,
            resource: b.as_entire_binding(),
        })
        .collect();
    ctx.device.create_bind_group(&wgpu::BindGroupDescriptor {
        label: Some(label),
        layout: &pipeline.get_bind_group_layout(0),
        entries: &entries,
    })
}

/// `groups` workgroups as a 2-D grid within the per-dimension limit.
pub fn grid(groups: u32, max_per_dim: u32) -> (u32, u32) {
    if groups <= max_per_dim {
        (groups.max(1), 1)
    } else {
        (max_per_dim, groups.div_ceil(max_per_dim))
    }
}

/// Copies `bytes` bytes of `src` from offset 0 into host memory.
pub fn read_back(
    ctx: &GpuContext,
    encoder: wgpu::CommandEncoder,
    copies: &[(&wgpu::Buffer, u64)],
) -> Result<Vec<Vec<u8>>, BackendError> {
    let mut encoder = encoder;
    let mut staging = Vec::new();
    for &(src, bytes) in copies {
        let dst = ctx.device.create_buffer(&wgpu::BufferDescriptor {
            label: Some("read-back"),
            size: bytes.max(4),
            usage: wgpu::BufferUsages::MAP_READ | wgpu::BufferUsages::COPY_DST,
            mapped_at_creation: false,
        });
        encoder.copy_buffer_to_buffer(src, 0, &dst, 0, bytes);
        staging.push((dst, bytes));
    }
    ctx.queue.submit([encoder.finish()]);
    let (tx, rx) = std::sync::mpsc::channel();
    for (i, (dst, _)) in staging.iter().enumerate() {
        let tx = tx.clone();
        dst.map_async(wgpu::MapMode::Read, .., move |r| {
            let _ = tx.send((i, r));
        });
    }
    let polled = ctx.device.poll(wgpu::PollType::wait_indefinitely());
    ctx.check()?;
    polled.map_err(|e| ctx.failed("waiting for the GPU", e))?;
    for _ in 0..staging.len() {
        let (i, r) = rx
            .recv()
            .map_err(|_| BackendError::Internal("a read-back never completed".into()))?;
        r.map_err(|e| ctx.failed(&format!("mapping read-back buffer {i}"), e))?;
    }
    staging
        .iter()
        .map(|(dst, bytes)| {
            let view = dst
                .get_mapped_range(..*bytes)
                .map_err(|e| ctx.failed("reading back", e))?;
            let out = view.to_vec();
            drop(view);
            dst.unmap();
            Ok(out)
        })
        .collect()
}
