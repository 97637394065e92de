//! The explorer's memory of where it has been: a coarse grid in the frame the robot
//! knows (its odometric pose estimate, periodically corrected). It grows as the robot
//! goes; nothing in it comes from the true world.
//!
//! Per cell it holds the steps the robot's centre spent there (*visits*), the steps at
//! which the centre was within the explored radius of the cell's centre (*seen*; a cell
//! seen at least once is *explored*), obstacle *sightings* (points where a reading put
//! a surface), a *penalty* for failed attempts to get there, and a *hardness* (extra
//! cost of passing through, where the robot got stuck). A cell is *sighted* with at
//! least [`VisitMemory::min_marks`] sightings, *given up* when never visited and its
//! penalty reached [`VisitMemory::give_up_penalty`], and *passable* when visited, or
//! explored, not sighted and not given up.

use std::cmp::Reverse;
use std::collections::BinaryHeap;

/// A cell index `(column, row)`: column ⌊x/cell⌋, row ⌊y/cell⌋ of the odometric frame.
pub type Cell = (i32, i32);

/// What the memory holds about one cell.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct CellState {
    /// Steps whose estimated position fell in the cell.
    pub visits: u32,
    /// Obstacle sightings in the cell.
    pub marks: u32,
    /// Added to the cell's cost as a target (failed attempts to reach it), cells.
    pub penalty: u32,
    /// Added to the cost of passing through the cell, cells.
    pub hardness: u32,
    /// Steps at which the robot's centre was within the explored radius of the cell's
    /// centre (> 0: explored).
    pub seen: u32,
}

/// The grid. Cells start unknown.
#[derive(Debug, Clone, PartialEq)]
pub struct VisitMemory {
    /// Cell side, mm.
    pub cell_mm: f64,
    /// Sightings that make a never-visited cell impassable (and a target of the
    /// [`TargetKind::Marked`] kind).
    pub min_marks: u32,
    /// Penalty at which a never-visited cell is given up: impassable, and a
    /// [`TargetKind::Marked`] target (below it, failed attempts only add cost).
    pub give_up_penalty: u32,
    /// Lowest column and row held.
    origin: Cell,
    cols: usize,
    rows: usize,
    cells: Vec<CellState>,
}

/// Growth margin when a cell outside the grid is touched, cells.
const MARGIN: i32 = 8;

/// Weights of [`VisitMemory::plan`]'s target costs, in cells of path.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PlanWeights {
    /// Per sight of a [`TargetKind::Revisit`] cell.
    pub visit: f64,
    /// Per step spent in a [`TargetKind::Revisit`] cell.
    pub dwell: f64,
}

/// What a planner found: the target cell, its cost and the path to it (start first).
#[derive(Debug, Clone, PartialEq)]
pub struct Plan {
    /// The chosen cell.
    pub target: Cell,
    /// Cells from the start's (inclusive) to the target (inclusive).
    pub path: Vec<Cell>,
    /// The target's cost (path cost + its kind's terms + noise).
    pub cost: f64,
    /// What sort of target it is.
    pub kind: TargetKind,
}

/// What sort of cell a target is.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum TargetKind {
    /// Not explored, not sighted, not given up: somewhere new.
    Frontier,
    /// Never visited, and sighted as an obstacle or given up.
    Marked,
    /// Passable: been there or near.
    Revisit,
}

impl VisitMemory {
    /// An empty memory of `cell_mm` cells around the cell holding `(x, y)` (mm).
    pub fn new(cell_mm: f64, min_marks: u32, give_up_penalty: u32, x: f64, y: f64) -> Self {
        let c = ((x / cell_mm).floor() as i32, (y / cell_mm).floor() as i32);
        let side = (2 * MARGIN + 1) as usize;
        VisitMemory {
            cell_mm,
            min_marks,
            give_up_penalty,
            origin: (c.0 - MARGIN, c.1 - MARGIN),
            cols: side,
            rows: side,
            cells: vec![CellState::default(); side * side],
        }
    }

    /// The cell holding the point `(x, y)`, mm.
    pub fn cell_of(&self, x: f64, y: f64) -> Cell {
        (
            (x / self.cell_mm).floor() as i32,
            (y / self.cell_mm).floor() as i32,
        )
    }

    /// The centre of a cell, mm.
    pub fn centre(&self, c: Cell) -> [f64; 2] {
        [
            (c.0 as f64 + 0.5) * self.cell_mm,
            (c.1 as f64 + 0.5) * self.cell_mm,
        ]
    }

    fn index(&self, c: Cell) -> Option<usize> {
        let dc = c.0 - self.origin.0;
        let dr = c.1 - self.origin.1;
        if dc < 0 || dr < 0 || dc as usize >= self.cols || dr as usize >= self.rows {
            None
        } else {
            Some(dr as usize * self.cols + dc as usize)
        }
    }

    /// The cell's state, growing the grid (with a margin) when it lies outside.
    fn state_mut(&mut self, c: Cell) -> &mut CellState {
        if self.index(c).is_none() {
            let c0 = self.origin.0.min(c.0 - MARGIN);
            let r0 = self.origin.1.min(c.1 - MARGIN);
            let c1 = (self.origin.0 + self.cols as i32 - 1).max(c.0 + MARGIN);
            let r1 = (self.origin.1 + self.rows as i32 - 1).max(c.1 + MARGIN);
            let (cols, rows) = ((c1 - c0 + 1) as usize, (r1 - r0 + 1) as usize);
            let mut cells = vec![CellState::default(); cols * rows];
            for r in 0..self.rows {
                for col in 0..self.cols {
                    let nc = (self.origin.0 + col as i32 - c0) as usize;
                    let nr = (self.origin.1 + r as i32 - r0) as usize;
                    cells[nr * cols + nc] = self.cells[r * self.cols + col];
                }
            }
            self.origin = (c0, r0);
            self.cols = cols;
            self.rows = rows;
            self.cells = cells;
        }
        let i = self.index(c).expect("grown to hold the cell");
        &mut self.cells[i]
    }

    /// What the memory holds about a cell (all zero outside the grid).
    pub fn state(&self, c: Cell) -> CellState {
        self.index(c)
            .map_or_else(CellState::default, |i| self.cells[i])
    }

    /// Counts one step spent at `(x, y)`, and one sight of every cell whose centre lies
    /// within `explore_mm` of it (and of its own cell).
    pub fn visit(&mut self, x: f64, y: f64, explore_mm: f64) {
        let c = self.cell_of(x, y);
        let s = self.state_mut(c);
        s.visits = s.visits.saturating_add(1);
        s.seen = s.seen.saturating_add(1);
        let reach = (explore_mm / self.cell_mm).ceil() as i32;
        for dr in -reach..=reach {
            for dc in -reach..=reach {
                let n = (c.0 + dc, c.1 + dr);
                let m = self.centre(n);
                if n != c && (m[0] - x).hypot(m[1] - y) <= explore_mm {
                    let t = self.state_mut(n);
                    t.seen = t.seen.saturating_add(1);
                }
            }
        }
    }

    /// Records an obstacle sighting at `(x, y)`, mm.
    pub fn mark(&mut self, x: f64, y: f64) {
        let s = self.state_mut(self.cell_of(x, y));
        s.marks = s.marks.saturating_add(1);
    }

    /// Seen as an obstacle: at least `min_marks` sightings.
    pub fn is_sighted(&self, c: Cell) -> bool {
        self.state(c).marks >= self.min_marks
    }

    /// Adds `amount` to a cell's cost as a target.
    pub fn penalize(&mut self, c: Cell, amount: u32) {
        let s = self.state_mut(c);
        s.penalty = s.penalty.saturating_add(amount);
    }

    /// Halves every cell's sightings, penalty and hardness (rounding down): old
    /// evidence fades, so that a cell closed by a few stray sightings or unlucky
    /// attempts opens again, while an obstacle the robot keeps seeing stays sighted.
    pub fn fade(&mut self) {
        for s in &mut self.cells {
            s.marks /= 2;
            s.penalty /= 2;
            s.hardness /= 2;
        }
    }

    /// A failed probe of `c`: `c` and the frontier cells next to it that made it
    /// promising are given up (the robot could not get through to them here).
    pub fn give_up_behind(&mut self, c: Cell) {
        let amount = self.give_up_penalty;
        let behind: Vec<Cell> = [(1, 0), (-1, 0), (0, 1), (0, -1)]
            .iter()
            .map(|&(dx, dy)| (c.0 + dx, c.1 + dy))
            .filter(|&n| self.target_kind(n) == TargetKind::Frontier)
            .collect();
        self.penalize(c, amount);
        for n in behind {
            self.penalize(n, amount);
        }
    }

    /// Adds `amount` to the cost of passing through a cell.
    pub fn harden(&mut self, c: Cell, amount: u32) {
        let s = self.state_mut(c);
        s.hardness = s.hardness.saturating_add(amount);
    }

    /// Can the search go through the cell: visited, or explored, not
    /// [sighted](VisitMemory::is_sighted) and not given up?
    pub fn is_passable(&self, c: Cell) -> bool {
        let s = self.state(c);
        s.visits > 0 || (s.seen > 0 && !self.is_sighted(c) && s.penalty < self.give_up_penalty)
    }

    /// Might the cell lead somewhere new: a 4-neighbour is a frontier cell (never seen,
    /// not sighted, not given up)?
    pub fn is_promising(&self, c: Cell) -> bool {
        [(1, 0), (-1, 0), (0, 1), (0, -1)]
            .iter()
            .any(|&(dx, dy)| self.target_kind((c.0 + dx, c.1 + dy)) == TargetKind::Frontier)
    }

    /// Which kind of target a cell is (see [`TargetKind`]).
    pub fn target_kind(&self, c: Cell) -> TargetKind {
        let s = self.state(c);
        if self.is_passable(c) {
            TargetKind::Revisit
        } else if self.is_sighted(c) || s.penalty >= self.give_up_penalty {
            TargetKind::Marked
        } else {
            TargetKind::Frontier
        }
    }

    /// The target to go to from `from`. The search runs over passable cells
    /// (8-connected, no corner cutting; entering a cell costs 1 plus its hardness) and
    /// also reaches, without going through, the cells 4-adjacent to them. Every cell it
    /// reaches but the start is a candidate; by rank:
    /// 1. [`TargetKind::Frontier`] (explore first);
    /// 2. [`TargetKind::Marked`] cells that are [promising](VisitMemory::is_promising)
    ///    and not given up (a narrow gap's cells hold the gap's edges: probe them);
    /// 3. [`TargetKind::Revisit`], costing `weights.visit`·seen more (go where the robot
    ///    has been least).
    ///
    /// The lowest rank wins, then the lowest cost: path cost + penalty + `noise()` (≥ 0,
    /// the caller's randomness, drawn once per candidate in a fixed order) + the rank's
    /// term. `None` when the search reaches nothing.
    pub fn plan(
        &self,
        from: Cell,
        weights: &PlanWeights,
        mut noise: impl FnMut() -> f64,
    ) -> Option<Plan> {
        let search = self.search(from)?;
        let mut best: Option<(u8, f64, usize, TargetKind)> = None;
        for (i, &d) in search.dist.iter().enumerate() {
            if d == u32::MAX || i == search.start {
                continue;
            }
            let c = search.cell(i);
            let s = self.state(c);
            let kind = self.target_kind(c);
            let rank = match kind {
                TargetKind::Frontier => 0,
                TargetKind::Marked if s.penalty < self.give_up_penalty && self.is_promising(c) => 1,
                TargetKind::Marked => continue,
                TargetKind::Revisit => 2,
            };
            let mut cost = d as f64 + noise() + s.penalty as f64;
            if kind == TargetKind::Revisit {
                cost += weights.visit * s.seen as f64 + weights.dwell * s.visits as f64;
            }
            if best.is_none_or(|(br, bc, _, _)| rank < br || (rank == br && cost < bc)) {
                best = Some((rank, cost, i, kind));
            }
        }
        let (_, cost, target, kind) = best?;
        Some(Plan {
            target: search.cell(target),
            path: search.path(target),
            cost,
            kind,
        })
    }

    /// The cheapest path from `from` to `to` as [`VisitMemory::plan`] searches, both
    /// ends included; `None` when the search does not reach `to`.
    pub fn path_between(&self, from: Cell, to: Cell) -> Option<Vec<Cell>> {
        let search = self.search(from)?;
        let j = search.index(to)?;
        (search.dist[j] != u32::MAX).then(|| search.path(j))
    }

    /// Dijkstra's search from `from` over passable cells; their 4-neighbours are
    /// reached but not expanded. Runs on the grid with a one-cell rim, so that the
    /// neighbours of edge cells have an index. Ties go by cell index: deterministic.
    fn search(&self, from: Cell) -> Option<Search> {
        let (w, h) = (self.cols + 2, self.rows + 2);
        let mut s = Search {
            origin: (self.origin.0 - 1, self.origin.1 - 1),
            w,
            h,
            start: 0,
            dist: vec![u32::MAX; w * h],
            parent: vec![usize::MAX; w * h],
        };
        s.start = s.index(from)?;
        let mut queue = BinaryHeap::new();
        s.dist[s.start] = 0;
        queue.push(Reverse((0u32, s.start)));
        const STEPS: [(i32, i32); 8] = [
            (1, 0),
            (-1, 0),
            (0, 1),
            (0, -1),
            (1, 1),
            (1, -1),
            (-1, 1),
            (-1, -1),
        ];
        while let Some(Reverse((d, i))) = queue.pop() {
            if d > s.dist[i] {
                continue;
            }
            let c = s.cell(i);
            // The start is expanded even when it is not passable (the robot is there).
            if i != s.start && !self.is_passable(c) {
                continue;
            }
            for (k, &(dx, dy)) in STEPS.iter().enumerate() {
                let n = (c.0 + dx, c.1 + dy);
                let Some(j) = s.index(n) else { continue };
                let passable = self.is_passable(n);
                // Diagonals only between passable cells, and not across a corner.
                if k >= 4
                    && !(passable
                        && self.is_passable((c.0 + dx, c.1))
                        && self.is_passable((c.0, c.1 + dy)))
                {
                    continue;
                }
                let nd = d.saturating_add(1 + self.state(n).hardness);
                if nd < s.dist[j] {
                    s.dist[j] = nd;
                    s.parent[j] = i;
                    if passable {
                        queue.push(Reverse((nd, j)));
                    }
                }
            }
        }
        Some(s)
    }
}

/// A finished search.
struct Search {
    origin: Cell,
    w: usize,
    h: usize,
    start: usize,
    dist: Vec<u32>,
    parent: Vec<usize>,
}

impl Search {
    fn index(&self, c: Cell) -> Option<usize> {
        let (dc, dr) = (c.0 - self.origin.0, c.1 - self.origin.1);
        (dc >= 0 && dr >= 0 && (dc as usize) < self.w && (dr as usize) < self.h)
            .then(|| dr as usize * self.w + dc as usize)
    }

    fn cell(&self, i: usize) -> Cell {
        (
            (i % self.w) as i32 + self.origin.0,
            (i / self.w) as i32 + self.origin.1,
        )
    }

    /// Start to `i`, both included.
    fn path(&self, mut i: usize) -> Vec<Cell> {
        let mut path = vec![self.cell(i)];
        while self.parent[i] != usize::MAX {
            i = self.parent[i];
            path.push(self.cell(i));
        }
        path.reverse();
        path
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn grows_and_keeps_counts() {
        let mut m = VisitMemory::new(50.0, 2, 30, 100.0, 100.0);
        m.visit(100.0, 100.0, 0.0);
        m.visit(5000.0, -3000.0, 0.0);
        m.mark(-800.0, 20.0);
        assert_eq!(m.state((2, 2)).visits, 1);
        assert_eq!(m.state((100, -60)).visits, 1);
        assert_eq!(m.state((-16, 0)).marks, 1);
        assert_eq!(m.target_kind((50, 50)), TargetKind::Frontier);
    }

    #[test]
    fn explores_around_the_centre() {
        let mut m = VisitMemory::new(50.0, 2, 30, 25.0, 25.0);
        m.visit(25.0, 25.0, 50.0);
        assert!(m.state((1, 0)).seen > 0 && m.state((0, -1)).seen > 0);
        assert_eq!(m.state((1, 1)).seen, 0, "the diagonal centre is 71 mm away");
        assert!(m.is_passable((1, 0)));
        m.mark(75.0, 25.0);
        m.mark(75.0, 25.0);
        assert!(!m.is_passable((1, 0)));
        assert_eq!(m.target_kind((1, 0)), TargetKind::Marked);
    }

    #[test]
    fn plans_to_the_nearest_frontier_around_a_sighting() {
        // A corridor of visited cells (0..5, 0), walls sighted above and below but at
        // (4, 1), and to the left.
        let mut m = VisitMemory::new(50.0, 1, 30, 25.0, 25.0);
        for c in 0..5 {
            m.visit(c as f64 * 50.0 + 25.0, 25.0, 0.0);
        }
        for c in 0..5 {
            if c != 4 {
                m.mark(c as f64 * 50.0 + 25.0, 75.0);
            }
            m.mark(c as f64 * 50.0 + 25.0, -25.0);
        }
        m.mark(-25.0, 25.0);
        // Only (4, 1) and (5, 0) are frontier cells; either beats the nearer ones.
        let w = PlanWeights {
            visit: 0.0,
            dwell: 0.0,
        };
        let p = m.plan((0, 0), &w, || 0.0).unwrap();
        assert_eq!(p.kind, TargetKind::Frontier);
        assert!(p.target == (5, 0) || p.target == (4, 1), "{p:?}");
        assert_eq!(p.path.first(), Some(&(0, 0)));
        assert_eq!(p.path.len(), 6);
        // Hardness routes around: no way around here, so the path is dearer but the
        // same.
        m.harden((2, 0), 10);
        let q = m.plan((0, 0), &w, || 0.0).unwrap();
        assert_eq!(q.path.len(), 6);
        assert!(q.cost >= 15.0, "{q:?}");
    }
}
