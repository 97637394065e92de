//! A map group: several maps of one grid fused from the same stops, one rule each,
//! so one network evaluation per (cell, stop) updates all of them. The unit of
//! work of [`crate::fusion::cpu_mapper::fuse_groups`], the GPU mapper and
//! `pipeline::Backend::fuse_groups`.

use crate::fusion::cpu_mapper::{FusionParams, MapStop};
use crate::fusion::global_map::GlobalMap;
use crate::{Error, Result};

/// Maps of one grid fused from the same stops, one rule (prior, clamps) each.
#[derive(Debug)]
pub struct FuseGroup<'a> {
    /// The maps (their J-sums are continued), all on one grid.
    pub maps: &'a mut [GlobalMap],
    /// One per map: rule, prior, clamps; all with one local-map radius.
    pub params: &'a [FusionParams],
    /// The stops, in log order.
    pub stops: &'a [MapStop],
}

impl FuseGroup<'_> {
    /// Checks the group's shape: one rule per map, one grid, one radius. `index`
    /// names the group in the message.
    pub fn check(&self, index: usize) -> Result<()> {
        let bad = |m: String| Err(Error::Usage(format!("fusion group {index}: {m}")));
        if self.maps.len() != self.params.len() {
            return bad(format!(
                "{} maps but {} fusion rules (one per map)",
                self.maps.len(),
                self.params.len()
            ));
        }
        let Some(first) = self.maps.first() else {
            return Ok(());
        };
        if !self.maps.iter().all(|m| same_grid(m, first)) {
            return bad("the maps of a group must share one grid".into());
        }
        let r = self.params[0].radius_mm;
        if !self
            .params
            .iter()
            .all(|p| p.radius_mm.to_bits() == r.to_bits())
        {
            return bad("the rules of a group must share one local-map radius".into());
        }
        Ok(())
    }
}

/// Whether two maps have the same grid (size, cell, origin; bit for bit).
pub fn same_grid(a: &GlobalMap, b: &GlobalMap) -> bool {
    a.cols == b.cols
        && a.rows == b.rows
        && a.cell_mm.to_bits() == b.cell_mm.to_bits()
        && a.origin_mm.map(f32::to_bits) == b.origin_mm.map(f32::to_bits)
        && a.sum.len() == b.sum.len()
}
