//! Where candidate grids are scored: on the CPU ([`CpuScorer`], the reference, in
//! parallel over jobs) or on the GPU (`gpu::GpuScorer`, the kernel
//! `shaders/correlative_match.wgsl`), a batch of jobs and their fields at a time.

use rayon::prelude::*;

use crate::refine::correlative::{score_grid, CandidateGrid, MatchPoint};
use crate::refine::match_field::MatchField;
use crate::Result;

/// One search: `points` (in the field's frame) over `grid` against one field of the
/// batch.
#[derive(Debug, Clone, PartialEq)]
pub struct ScoreJob {
    /// Index of the field in the batch's fields.
    pub field: usize,
    /// The moving points, already in the field's frame.
    pub points: Vec<MatchPoint>,
    /// The candidates.
    pub grid: CandidateGrid,
}

/// Scores candidate grids.
pub trait Scorer {
    /// The scores of every job's grid against its field, in job order
    /// ([`score_grid`]'s layout).
    fn score(&mut self, fields: &[MatchField], jobs: &[ScoreJob]) -> Result<Vec<Vec<f32>>>;
    /// A name for reports (`cpu`, or the GPU adapter).
    fn describe(&self) -> String;
}

/// The CPU reference, in parallel over jobs.
#[derive(Debug, Default)]
pub struct CpuScorer;

impl Scorer for CpuScorer {
    fn score(&mut self, fields: &[MatchField], jobs: &[ScoreJob]) -> Result<Vec<Vec<f32>>> {
        Ok(jobs
            .par_iter()
            .map(|j| score_grid(&fields[j.field], &j.points, &j.grid))
            .collect())
    }

    fn describe(&self) -> String {
        "cpu".into()
    }
}
