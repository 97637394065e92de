//! The GPU context: instance, adapter, device and queue, built once per process.
//!
//! The adapter comes from the environment, as in wgpu's own tools:
//! `WGPU_BACKEND` (e.g. `vulkan`) picks the backends, `WGPU_ADAPTER_NAME` a
//! case-insensitive substring of the adapter's name (e.g. `llvmpipe` for Mesa's
//! lavapipe), `WGPU_POWER_PREF` (`low`/`high`) the preference otherwise.
//!
//! Mesa's Vulkan device-select layer prints "XDG_RUNTIME_DIR is invalid or not set"
//! (twice) when that variable does not name a folder, as in containers and cron jobs.
//! Before the first instance is created, gridfuse sets `NODEVICE_SELECT=1` for its own
//! process in exactly that case, unless the user set `NODEVICE_SELECT` (to anything):
//! the layer only reorders the adapters, and gridfuse chooses its adapter itself.

use crate::error::{Error, Result};

/// Device, queue and the adapter's description; cheap to share (`wgpu` handles are
/// reference-counted), so mappers clone what they need.
#[derive(Debug, Clone)]
pub struct GpuContext {
    /// The adapter in use.
    pub adapter: wgpu::Adapter,
    /// The logical device.
    pub device: wgpu::Device,
    /// Its queue.
    pub queue: wgpu::Queue,
    /// Adapter name, backend and driver, as reported by wgpu.
    pub info: wgpu::AdapterInfo,
}

/// Environment variable naming the adapter (substring of its name, any case).
pub const ADAPTER_NAME_ENV: &str = "WGPU_ADAPTER_NAME";

/// Mesa's switch for its device-select layer.
pub const NODEVICE_SELECT_ENV: &str = "NODEVICE_SELECT";

/// Silences Mesa's device-select layer when it would only complain (see the module
/// docs); runs once per process, before the first instance. The binary calls it first
/// thing, before any thread starts.
pub fn quiet_device_select() {
    static ONCE: std::sync::Once = std::sync::Once::new();
    ONCE.call_once(|| {
        let runtime_dir_ok = std::env::var_os("XDG_RUNTIME_DIR")
            .is_some_and(|d| !d.is_empty() && std::path::Path::new(&d).is_dir());
        if !runtime_dir_ok && std::env::var_os(NODEVICE_SELECT_ENV).is_none() {
            // Changing the environment races with threads reading it; gridfuse's own
            // threads do not, and the binary does this before starting any.
            std::env::set_var(NODEVICE_SELECT_ENV, "1");
        }
    });
}

fn instance() -> wgpu::Instance {
    quiet_device_select();
    wgpu::Instance::new(wgpu::InstanceDescriptor::new_without_display_handle_from_env())
}

/// Chooses the adapter the environment asks for; `Error::NoAdapter` when there is none.
fn choose_adapter(instance: &wgpu::Instance) -> Result<wgpu::Adapter> {
    let backends = wgpu::Backends::from_env().unwrap_or(wgpu::Backends::all());
    match std::env::var(ADAPTER_NAME_ENV) {
        Ok(want) if !want.is_empty() => {
            let adapters = pollster::block_on(instance.enumerate_adapters(backends));
            let names: Vec<String> = adapters.iter().map(|a| a.get_info().name).collect();
            adapters
                .into_iter()
                .find(|a| {
                    a.get_info()
                        .name
                        .to_lowercase()
                        .contains(&want.to_lowercase())
                })
                .ok_or_else(|| {
                    Error::NoAdapter(format!(
                        "{ADAPTER_NAME_ENV}={want:?} matches none of the adapters found: [{}]",
                        names.join(", ")
                    ))
                })
        }
        _ => pollster::block_on(instance.request_adapter(&wgpu::RequestAdapterOptions {
            power_preference: wgpu::PowerPreference::from_env().unwrap_or_default(),
            ..Default::default()
        }))
        .map_err(|e| {
            let chosen = std::env::var("WGPU_BACKEND")
                .map(|b| format!(" with WGPU_BACKEND={b:?}"))
                .unwrap_or_default();
            Error::NoAdapter(format!(
                "{e}{chosen}. Install a Vulkan driver (e.g. Mesa's lavapipe, package \
                 mesa-vulkan-drivers), choose one with WGPU_BACKEND / {ADAPTER_NAME_ENV}, \
                 or map with --backend cpu"
            ))
        }),
    }
}

/// Whether an adapter the environment allows exists (no device is created).
pub fn adapter_available() -> bool {
    choose_adapter(&instance()).is_ok()
}

impl GpuContext {
    /// Opens the adapter chosen by the environment and a device on it; with `verbose`,
    /// prints the adapter on stderr.
    pub fn new(verbose: bool) -> Result<GpuContext> {
        let instance = instance();
        let adapter = choose_adapter(&instance)?;
        let info = adapter.get_info();
        // WebGPU's default limits, with the adapter's own where larger maps or denser
        // per-stop records need them (the map is one storage buffer).
        let have = adapter.limits();
        let limits = wgpu::Limits {
            max_storage_buffer_binding_size: have.max_storage_buffer_binding_size,
            max_buffer_size: have.max_buffer_size,
            min_uniform_buffer_offset_alignment: have.min_uniform_buffer_offset_alignment,
            ..wgpu::Limits::default()
        };
        let (device, queue) = pollster::block_on(adapter.request_device(&wgpu::DeviceDescriptor {
            label: Some("gridfuse"),
            required_features: wgpu::Features::empty(),
            required_limits: limits,
            experimental_features: wgpu::ExperimentalFeatures::disabled(),
            memory_hints: wgpu::MemoryHints::Performance,
            trace: wgpu::Trace::Off,
        }))
        .map_err(|e| Error::Gpu(format!("cannot open a device on {}: {e}", info.name)))?;
        let ctx = GpuContext {
            adapter,
            device,
            queue,
            info,
        };
        if verbose {
            eprintln!("gridfuse: GPU adapter: {}", ctx.adapter_description());
        }
        Ok(ctx)
    }

    /// One line naming the adapter: name, backend, device type and driver.
    pub fn adapter_description(&self) -> String {
        let i = &self.info;
        let driver = [i.driver.as_str(), i.driver_info.as_str()]
            .iter()
            .filter(|s| !s.is_empty())
            .cloned()
            .collect::<Vec<_>>()
            .join(" ");
        format!(
            "{} ({:?}, {:?}, {})",
            i.name, i.backend, i.device_type, driver
        )
    }

    /// Waits for a submission to finish.
    pub fn wait(&self, submission: wgpu::SubmissionIndex) -> Result<()> {
        self.device
            .poll(wgpu::PollType::Wait {
                submission_index: Some(submission),
                timeout: None,
            })
            .map(|_| ())
            .map_err(|e| Error::Gpu(format!("waiting for the GPU: {e}")))
    }

    /// Runs `f` inside a validation + out-of-memory error scope, turning any error
    /// raised by it into `Error::Gpu` naming `what`.
    pub fn checked<T>(&self, what: &str, f: impl FnOnce() -> T) -> Result<T> {
        let oom = self.device.push_error_scope(wgpu::ErrorFilter::OutOfMemory);
        let val = self.device.push_error_scope(wgpu::ErrorFilter::Validation);
        let out = f();
        let e_val = pollster::block_on(val.pop());
        let e_oom = pollster::block_on(oom.pop());
        match e_val.or(e_oom) {
            Some(e) => Err(Error::Gpu(format!("{what}: {e}"))),
            None => Ok(out),
        }
    }
}
