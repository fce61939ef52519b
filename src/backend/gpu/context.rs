//! Adapter choice and device creation; errors captured instead of wgpu's panicking default.

use std::sync::{Arc, Mutex};

use crate::error::BackendError;

/// A device and queue with the adapter they came from. Uncaptured validation errors and device
/// loss are recorded here and turned into [`BackendError`]s by [`GpuContext::check`].
pub struct GpuContext {
    /// The device.
    pub device: wgpu::Device,
    /// Its queue.
    pub queue: wgpu::Queue,
    /// The adapter's description.
    pub adapter: wgpu::AdapterInfo,
    errors: Arc<Mutex<Vec<wgpu::Error>>>,
    lost: Arc<Mutex<Option<String>>>,
}

fn rank(t: wgpu::DeviceType) -> u8 {
    match t {
        wgpu::DeviceType::DiscreteGpu => 0,
        wgpu::DeviceType::IntegratedGpu => 1,
        wgpu::DeviceType::VirtualGpu => 2,
        wgpu::DeviceType::Other => 3,
        wgpu::DeviceType::Cpu => 4,
    }
}

/// True for adapters that are real GPUs (not lavapipe or another CPU driver).
pub fn is_hardware(t: wgpu::DeviceType) -> bool {
    rank(t) <= 2
}

/// Mesa's vendor id on Vulkan (`VK_VENDOR_ID_MESA`), which lavapipe reports.
const MESA_VULKAN_VENDOR: u32 = 0x10005;

/// True for Mesa's lavapipe on Vulkan, the adapter the shaders match bit for bit: identified by
/// API, device type and driver, not by name (Mesa's GL driver is also called llvmpipe, but naga's
/// GLSL through it is another compiler and rounds differently).
pub fn is_lavapipe(info: &wgpu::AdapterInfo) -> bool {
    info.backend == wgpu::Backend::Vulkan
        && info.device_type == wgpu::DeviceType::Cpu
        && (info.driver.eq_ignore_ascii_case("llvmpipe") || info.vendor == MESA_VULKAN_VENDOR)
}

/// The order adapters are taken in: real GPUs first, and among adapters of one kind lavapipe
/// (bit-identical) and then the native APIs before GL.
fn preference(info: &wgpu::AdapterInfo) -> (u8, bool, bool) {
    (
        rank(info.device_type),
        !is_lavapipe(info),
        info.backend == wgpu::Backend::Gl,
    )
}

/// An adapter wgpu sees, described without opening it (`psonn.backends()`); its agreement is
/// that of the exact numerics (fast numerics are held to the bounds on every adapter).
#[derive(Clone, Debug, PartialEq, serde::Serialize)]
pub struct AdapterSummary {
    /// The adapter's name.
    pub name: String,
    /// Its driver.
    pub driver: String,
    /// The graphics API (`Vulkan`, `Gl`, …).
    pub graphics_backend: String,
    /// `DiscreteGpu`, `IntegratedGpu`, `Cpu`, …
    pub device_type: String,
    /// A real GPU (what `--backend auto` takes).
    pub hardware: bool,
    /// How its results compare with the CPU backend's.
    pub agreement: crate::backend::Agreement,
}

/// Every adapter of the backends `WGPU_BACKEND` allows, best first (the order
/// [`GpuContext::open`] takes them in).
pub fn adapters() -> Vec<AdapterSummary> {
    let desc = wgpu::InstanceDescriptor::new_without_display_handle_from_env();
    let backends = desc.backends;
    let instance = wgpu::Instance::new(desc);
    let mut infos: Vec<wgpu::AdapterInfo> =
        pollster::block_on(instance.enumerate_adapters(backends))
            .iter()
            .map(|a| a.get_info())
            .collect();
    infos.sort_by_key(preference);
    infos
        .into_iter()
        .map(|i| AdapterSummary {
            agreement: if is_lavapipe(&i) {
                crate::backend::Agreement::BitIdentical
            } else {
                crate::backend::Agreement::Bounded
            },
            hardware: is_hardware(i.device_type),
            device_type: format!("{:?}", i.device_type),
            graphics_backend: format!("{:?}", i.backend),
            driver: i.driver,
            name: i.name,
        })
        .collect()
}

impl GpuContext {
    /// Opens the best adapter whose name contains `filter` (case-insensitive); with
    /// `hardware_only`, CPU drivers such as lavapipe are skipped. Backends follow `WGPU_BACKEND`
    /// (CI sets `vulkan`).
    pub fn open(filter: Option<&str>, hardware_only: bool) -> Result<Self, BackendError> {
        let desc = wgpu::InstanceDescriptor::new_without_display_handle_from_env();
        let backends = desc.backends;
        let instance = wgpu::Instance::new(desc);
        let mut adapters = pollster::block_on(instance.enumerate_adapters(backends));
        let names: Vec<String> = adapters
            .iter()
            .map(|a| {
                let i = a.get_info();
                format!("{} ({:?}, {:?})", i.name, i.backend, i.device_type)
            })
            .collect();
        adapters.retain(|a| {
            let info = a.get_info();
            let name_ok =
                filter.is_none_or(|f| info.name.to_lowercase().contains(&f.to_lowercase()));
            name_ok && (!hardware_only || is_hardware(info.device_type))
        });
        adapters.sort_by_key(|a| preference(&a.get_info()));
        let Some(adapter) = adapters.into_iter().next() else {
            let wanted = match (filter, hardware_only) {
                (Some(f), _) => format!("no adapter named like '{f}'"),
                (None, true) => "no hardware GPU adapter".to_string(),
                (None, false) => "no GPU adapter".to_string(),
            };
            let seen = if names.is_empty() {
                "none; a GPU driver is needed, e.g. Mesa's mesa-vulkan-drivers (lavapipe, Vulkan on the CPU) or libgl1-mesa-dri and libegl-mesa0 (GL)".to_string()
            } else {
                names.join("; ")
            };
            return Err(BackendError::Unavailable(format!(
                "{wanted} found (adapters seen: {seen})"
            )));
        };
        let info = adapter.get_info();
        // The adapter's own limits: a large swarm needs bindings beyond the 128 MiB default.
        let limits = adapter.limits();
        let (device, queue) = pollster::block_on(adapter.request_device(&wgpu::DeviceDescriptor {
            label: Some("psonn"),
            required_limits: limits,
            ..Default::default()
        }))
        .map_err(|e| {
            BackendError::Unavailable(format!("{}: cannot open the device: {e}", info.name))
        })?;
        let errors = Arc::new(Mutex::new(Vec::new()));
        let lost = Arc::new(Mutex::new(None));
        let sink = errors.clone();
        device.on_uncaptured_error(Arc::new(move |e: wgpu::Error| {
            if let Ok(mut v) = sink.lock() {
                v.push(e);
            }
        }));
        let lost_sink = lost.clone();
        device.set_device_lost_callback(move |reason, message| {
            if let Ok(mut l) = lost_sink.lock() {
                *l = Some(format!("{reason:?}: {message}"));
            }
        });
        Ok(Self {
            device,
            queue,
            adapter: info,
            errors,
            lost,
        })
    }

    /// wgpu's `source` while doing `what`, as an error naming the adapter.
    pub fn failed(
        &self,
        what: &str,
        source: impl std::error::Error + Send + Sync + 'static,
    ) -> BackendError {
        BackendError::Device {
            adapter: self.adapter.name.clone(),
            what: what.to_string(),
            source: Box::new(source),
        }
    }

    /// The first recorded device loss or uncaptured error, as an error naming it.
    pub fn check(&self) -> Result<(), BackendError> {
        if let Some(l) = self.lost.lock().ok().and_then(|l| l.clone()) {
            return Err(BackendError::Internal(format!(
                "GPU device lost ({}): {l}",
                self.adapter.name
            )));
        }
        if let Some(e) = self
            .errors
            .lock()
            .ok()
            .and_then(|mut v| (!v.is_empty()).then(|| v.remove(0)))
        {
            return Err(self.failed("running the shaders", e));
        }
        Ok(())
    }
}
