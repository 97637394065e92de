//! Small helpers over wgpu buffers: storage buffers that grow and are reused,
//! uniform buffers, and a blocking read-back.

use crate::error::{Error, Result};
use crate::gpu::context::GpuContext;

/// A storage buffer reused across calls; it grows (to a power of two) when a batch
/// needs more room and never shrinks.
#[derive(Debug)]
pub struct GrowBuffer {
    label: &'static str,
    usage: wgpu::BufferUsages,
    buffer: wgpu::Buffer,
}

/// Smallest buffer ever created: bindings may not be empty.
const MIN_BYTES: u64 = 256;

impl GrowBuffer {
    /// An empty storage buffer named `label` with `usage` (plus COPY_DST).
    pub fn new(ctx: &GpuContext, label: &'static str, usage: wgpu::BufferUsages) -> Self {
        let usage = usage | wgpu::BufferUsages::COPY_DST;
        GrowBuffer {
            label,
            usage,
            buffer: create(ctx, label, MIN_BYTES, usage),
        }
    }

    /// Makes room for at least `bytes` bytes (the contents are lost when it grows).
    pub fn reserve(&mut self, ctx: &GpuContext, bytes: u64) -> Result<()> {
        let need = bytes.max(MIN_BYTES);
        if need > self.buffer.size() {
            let limits = ctx.device.limits();
            let max = if self.usage.contains(wgpu::BufferUsages::STORAGE) {
                limits
                    .max_storage_buffer_binding_size
                    .min(limits.max_buffer_size)
            } else {
                limits.max_buffer_size
            };
            if need > max {
                return Err(Error::Gpu(format!(
                    "{}: {need} bytes exceed the device's limit of {max} bytes",
                    self.label
                )));
            }
            // Rounded up to whole MiB (not to a power of two, which could take up to
            // twice the memory bound a batch was sized for).
            let size = need
                .div_ceil(1 << 20)
                .saturating_mul(1 << 20)
                .min(max)
                .max(need);
            self.buffer = create(ctx, self.label, size, self.usage);
        }
        Ok(())
    }

    /// Writes `data` at offset 0, growing the buffer first if it is too small.
    pub fn write(&mut self, ctx: &GpuContext, data: &[u8]) -> Result<()> {
        self.reserve(ctx, data.len() as u64)?;
        if !data.is_empty() {
            ctx.queue.write_buffer(&self.buffer, 0, data);
        }
        Ok(())
    }

    /// The buffer, for binding.
    pub fn buffer(&self) -> &wgpu::Buffer {
        &self.buffer
    }
}

fn create(ctx: &GpuContext, label: &str, size: u64, usage: wgpu::BufferUsages) -> wgpu::Buffer {
    // Sizes must be multiples of 4 for writes and copies.
    let size = size.div_ceil(16) * 16;
    ctx.device.create_buffer(&wgpu::BufferDescriptor {
        label: Some(label),
        size,
        usage,
        mapped_at_creation: false,
    })
}

/// A uniform buffer of `size` bytes.
pub fn uniform_buffer(ctx: &GpuContext, label: &str, size: u64) -> wgpu::Buffer {
    create(
        ctx,
        label,
        size,
        wgpu::BufferUsages::UNIFORM | wgpu::BufferUsages::COPY_DST,
    )
}

/// A buffer the CPU reads results from.
pub fn readback_buffer(ctx: &GpuContext, label: &str, size: u64) -> wgpu::Buffer {
    create(
        ctx,
        label,
        size,
        wgpu::BufferUsages::MAP_READ | wgpu::BufferUsages::COPY_DST,
    )
}

/// Maps `buffer` (after `submission`), hands its first `len` bytes to `f`, unmaps.
pub fn read_mapped<T>(
    ctx: &GpuContext,
    buffer: &wgpu::Buffer,
    len: u64,
    submission: wgpu::SubmissionIndex,
    f: impl FnOnce(&[u8]) -> T,
) -> Result<T> {
    let slice = buffer.slice(..len);
    let (tx, rx) = std::sync::mpsc::channel();
    slice.map_async(wgpu::MapMode::Read, move |r| {
        let _ = tx.send(r);
    });
    ctx.wait(submission)?;
    rx.recv()
        .map_err(|_| Error::Gpu("read-back callback never ran".into()))?
        .map_err(|e| Error::Gpu(format!("mapping the read-back buffer: {e}")))?;
    let out = {
        let view = slice
            .get_mapped_range()
            .map_err(|e| Error::Gpu(format!("reading the read-back buffer: {e}")))?;
        f(&view)
    };
    buffer.unmap();
    Ok(out)
}

/// A bind-group-layout entry for a compute-stage buffer.
pub fn buffer_entry(binding: u32, ty: wgpu::BufferBindingType) -> wgpu::BindGroupLayoutEntry {
    wgpu::BindGroupLayoutEntry {
        binding,
        visibility: wgpu::ShaderStages::COMPUTE,
        ty: wgpu::BindingType::Buffer {
            ty,
            has_dynamic_offset: false,
            min_binding_size: None,
        },
        count: None,
    }
}

/// A read-only storage buffer entry.
pub fn storage_ro(binding: u32) -> wgpu::BindGroupLayoutEntry {
    buffer_entry(
        binding,
        wgpu::BufferBindingType::Storage { read_only: true },
    )
}

/// A uniform buffer entry.
pub fn uniform(binding: u32) -> wgpu::BindGroupLayoutEntry {
    buffer_entry(binding, wgpu::BufferBindingType::Uniform)
}

/// Workgroup counts (x, y) for `n` workgroups under the per-dimension limit.
pub fn split_dispatch(n: u32, max_per_dim: u32) -> (u32, u32) {
    if n <= max_per_dim {
        (n.max(1), 1)
    } else {
        (max_per_dim, n.div_ceil(max_per_dim))
    }
}
