//! The correlative-matching kernel (`shaders/correlative_match.wgsl`) behind the
//! refiner's [`Scorer`] trait: a batch of searches per dispatch, one invocation per
//! candidate, workgroups (shifts, rotation, search). The points' cells under each
//! rotation are found here, on the CPU, with the twin's own
//! [`crate::refine::correlative::rotated_cell`]; the kernel shifts and sums. Twin of
//! [`crate::refine::correlative::score_grid`]; the CPU fills the rotation tables, so
//! both turn the points by the same cosines and sines.
//!
//! A batch's fields, points and scores go in storage buffers that grow and are
//! reused; a batch larger than [`MAX_BATCH_BYTES`] (or than the device's binding
//! limit) is cut into several dispatches.

use crate::error::{Error, Result};
use crate::gpu::buffers::{self, GrowBuffer};
use crate::gpu::context::GpuContext;
use crate::gpu::layout::{GpuMatchSearch, Kernel, MATCH_WORKGROUP, MAX_WORKGROUPS_PER_DIM};
use crate::gpu::mapper::kernel_module;
use crate::refine::correlative::rotated_cell;
use crate::refine::match_field::MatchField;
use crate::refine::scorer::{ScoreJob, Scorer};

/// Most bytes of fields, points and scores one dispatch takes.
pub const MAX_BATCH_BYTES: u64 = 96 << 20;

/// The GPU scorer: context, pipeline and buffers, built once.
#[derive(Debug)]
pub struct GpuScorer {
    ctx: GpuContext,
    pipeline: wgpu::ComputePipeline,
    bind_layout: wgpu::BindGroupLayout,
    searches: GrowBuffer,
    fields: GrowBuffer,
    weights: GrowBuffer,
    cells: GrowBuffer,
    scores: GrowBuffer,
    /// Dispatches made so far.
    pub dispatches: u64,
}

impl GpuScorer {
    /// Compiles the kernel.
    pub fn new(ctx: &GpuContext) -> Result<GpuScorer> {
        let module = kernel_module(ctx, Kernel::CorrelativeMatch)?;
        let dev = &ctx.device;
        let bind_layout = dev.create_bind_group_layout(&wgpu::BindGroupLayoutDescriptor {
            label: Some("gridfuse.correlative_match"),
            entries: &[
                buffers::storage_ro(0),
                buffers::storage_ro(1),
                buffers::storage_ro(2),
                buffers::storage_ro(3),
                buffers::buffer_entry(4, wgpu::BufferBindingType::Storage { read_only: false }),
            ],
        });
        let layout = dev.create_pipeline_layout(&wgpu::PipelineLayoutDescriptor {
            label: Some("gridfuse.correlative_match"),
            bind_group_layouts: &[Some(&bind_layout)],
            immediate_size: 0,
        });
        let pipeline = ctx.checked(
            "building the pipeline of shaders/correlative_match.wgsl",
            || {
                dev.create_compute_pipeline(&wgpu::ComputePipelineDescriptor {
                    label: Some("gridfuse.correlative_match"),
                    layout: Some(&layout),
                    module: &module,
                    entry_point: Some(Kernel::CorrelativeMatch.entry_point()),
                    compilation_options: wgpu::PipelineCompilationOptions::default(),
                    cache: None,
                })
            },
        )?;
        let storage = wgpu::BufferUsages::STORAGE;
        Ok(GpuScorer {
            searches: GrowBuffer::new(ctx, "gridfuse.match.searches", storage),
            fields: GrowBuffer::new(ctx, "gridfuse.match.fields", storage),
            weights: GrowBuffer::new(ctx, "gridfuse.match.weights", storage),
            cells: GrowBuffer::new(ctx, "gridfuse.match.cells", storage),
            scores: GrowBuffer::new(
                ctx,
                "gridfuse.match.scores",
                storage | wgpu::BufferUsages::COPY_SRC,
            ),
            ctx: ctx.clone(),
            pipeline,
            bind_layout,
            dispatches: 0,
        })
    }

    /// Scores `jobs[range]` in one dispatch.
    fn dispatch(&mut self, fields: &[MatchField], jobs: &[ScoreJob]) -> Result<Vec<Vec<f32>>> {
        let ctx = self.ctx.clone();
        let mut field_at: Vec<Option<u32>> = vec![None; fields.len()];
        let mut field_values: Vec<[f32; 2]> = Vec::new();
        let mut weights: Vec<[f32; 2]> = Vec::new();
        let mut turned: Vec<[i32; 2]> = Vec::new();
        let mut recs = Vec::with_capacity(jobs.len());
        let mut out = 0u32;
        let mut widest = 0usize;
        let mut most_rot = 0usize;
        for j in jobs {
            let f = &fields[j.field];
            let offset = match field_at[j.field] {
                Some(o) => o,
                None => {
                    let o = field_values.len() as u32;
                    field_values.extend(f.occ.iter().zip(&f.free).map(|(&a, &b)| [a, b]));
                    field_at[j.field] = Some(o);
                    o
                }
            };
            let rot = j.grid.rotations();
            recs.push(GpuMatchSearch {
                origin_mm: f.origin_mm,
                pivot_mm: j.grid.pivot_mm,
                cell_mm: f.cell_mm,
                cols: f.cols as u32,
                rows: f.rows as u32,
                field_offset: offset,
                weight_offset: weights.len() as u32,
                n_points: j.points.len() as u32,
                cell_offset: turned.len() as u32,
                n_rot: rot.len() as u32,
                half_cells: j.grid.half_cells,
                side: j.grid.side() as u32,
                out_offset: out,
                _pad: 0,
            });
            weights.extend(j.points.iter().map(|p| [p.a, p.b]));
            for cs in &rot {
                turned.extend(
                    j.points
                        .iter()
                        .map(|p| rotated_cell(f, p, j.grid.pivot_mm, *cs)),
                );
            }
            out += j.grid.len() as u32;
            widest = widest.max(j.grid.side() * j.grid.side());
            most_rot = most_rot.max(j.grid.thetas());
        }
        let groups_x = (widest as u32).div_ceil(MATCH_WORKGROUP);
        if groups_x > MAX_WORKGROUPS_PER_DIM || most_rot as u32 > MAX_WORKGROUPS_PER_DIM {
            return Err(Error::Gpu(format!(
                "a search of {widest} shifts × {most_rot} rotations is more than one dispatch can hold"
            )));
        }
        self.searches.write(&ctx, bytemuck::cast_slice(&recs))?;
        self.fields
            .write(&ctx, bytemuck::cast_slice(&field_values))?;
        self.weights.write(&ctx, bytemuck::cast_slice(&weights))?;
        self.cells.write(&ctx, bytemuck::cast_slice(&turned))?;
        let out_bytes = u64::from(out) * 4;
        self.scores.reserve(&ctx, out_bytes)?;
        let readback = buffers::readback_buffer(&ctx, "gridfuse.match.readback", out_bytes.max(4));
        let submission = ctx.checked("scoring match candidates", || {
            let bind = ctx.device.create_bind_group(&wgpu::BindGroupDescriptor {
                label: Some("gridfuse.correlative_match"),
                layout: &self.bind_layout,
                entries: &[
                    entry(0, self.searches.buffer()),
                    entry(1, self.fields.buffer()),
                    entry(2, self.weights.buffer()),
                    entry(3, self.cells.buffer()),
                    entry(4, self.scores.buffer()),
                ],
            });
            let mut enc = ctx
                .device
                .create_command_encoder(&wgpu::CommandEncoderDescriptor {
                    label: Some("gridfuse.correlative_match"),
                });
            {
                let mut pass = enc.begin_compute_pass(&wgpu::ComputePassDescriptor {
                    label: Some("gridfuse.correlative_match"),
                    timestamp_writes: None,
                });
                pass.set_pipeline(&self.pipeline);
                pass.set_bind_group(0, &bind, &[]);
                pass.dispatch_workgroups(
                    groups_x.max(1),
                    most_rot.max(1) as u32,
                    jobs.len() as u32,
                );
            }
            enc.copy_buffer_to_buffer(self.scores.buffer(), 0, &readback, 0, out_bytes.max(4));
            ctx.queue.submit([enc.finish()])
        })?;
        self.dispatches += 1;
        let flat: Vec<f32> =
            buffers::read_mapped(&ctx, &readback, out_bytes.max(4), submission, |b| {
                bytemuck::cast_slice::<u8, f32>(b).to_vec()
            })?;
        Ok(recs
            .iter()
            .zip(jobs)
            .map(|(r, j)| {
                flat[r.out_offset as usize..r.out_offset as usize + j.grid.len()].to_vec()
            })
            .collect())
    }
}

fn entry(binding: u32, b: &wgpu::Buffer) -> wgpu::BindGroupEntry<'_> {
    wgpu::BindGroupEntry {
        binding,
        resource: b.as_entire_binding(),
    }
}

/// Bytes one job adds to a dispatch (its field counted in full).
fn job_bytes(fields: &[MatchField], j: &ScoreJob) -> u64 {
    let f = &fields[j.field];
    (f.occ.len() as u64) * 8 + (j.points.len() as u64) * 16 + (j.grid.len() as u64) * 4 + 64
}

impl Scorer for GpuScorer {
    fn score(&mut self, fields: &[MatchField], jobs: &[ScoreJob]) -> Result<Vec<Vec<f32>>> {
        let limits = self.ctx.device.limits();
        let cap = MAX_BATCH_BYTES
            .min(limits.max_storage_buffer_binding_size)
            .min(limits.max_buffer_size);
        let mut out = Vec::with_capacity(jobs.len());
        let mut start = 0;
        while start < jobs.len() {
            let mut end = start;
            let mut bytes = 0u64;
            while end < jobs.len() && end - start < MAX_WORKGROUPS_PER_DIM as usize {
                let b = job_bytes(fields, &jobs[end]);
                if end > start && bytes + b > cap {
                    break;
                }
                bytes += b;
                end += 1;
            }
            out.extend(self.dispatch(fields, &jobs[start..end])?);
            start = end;
        }
        Ok(out)
    }

    fn describe(&self) -> String {
        format!("gpu ({})", self.ctx.info.name)
    }
}
