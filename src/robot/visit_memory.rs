//! The explorer's memory of where it has been: a coarse grid in the frame the robot
//! knows (its odometric pose estimate, periodically corrected), holding per cell the
//! steps spent there, the obstacle sightings, and a penalty for failed attempts to get
//! there. It grows as the robot goes; nothing in it comes from the true world.

use std::cmp::Reverse;
use std::collections::BinaryHeap;

/// A cell index `(column, row)`: column ⌊x/cell⌋, row ⌊y/cell⌋ of the odometric frame.
pub type Cell = (i32, i32);

/// The grid. Cells start unknown: no visits, no sightings.
#[derive(Debug, Clone, PartialEq)]
pub struct VisitMemory {
    /// Cell side, mm.
    pub cell_mm: f64,
    /// Lowest column and row held.
    origin: Cell,
    cols: usize,
    rows: usize,
    /// Steps whose estimated position fell in the cell.
    visits: Vec<u32>,
    /// Obstacle sightings in the cell (a sensed surface point, or just behind one).
    marks: Vec<u32>,
    /// Added to the cell's cost as a target (failed attempts to reach it).
    penalty: Vec<u32>,
    /// Added to the cost of passing through the cell (the robot got stuck there).
    hardness: Vec<u32>,
}

/// Growth margin when a cell outside the grid is touched, cells.
const MARGIN: i32 = 8;

/// Weights of [`VisitMemory::plan`]'s target costs, in cells of path.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PlanWeights {
    /// Per step spent in a visited cell.
    pub visit: f64,
    /// For a frontier cell with obstacle sightings.
    pub marked: f64,
    /// Sightings that make a frontier cell "marked".
    pub min_marks: u32,
}

/// What a planner found: the target cell, its cost and the path to it (start first).
#[derive(Debug, Clone, PartialEq)]
pub struct Plan {
    /// The chosen cell.
    pub target: Cell,
    /// Cells from the start's (inclusive) to the target (inclusive).
    pub path: Vec<Cell>,
    /// Cost the choice minimised (path cost + visit and penalty terms + noise).
    pub cost: f64,
    /// Whether the target was never visited (a frontier cell).
    pub frontier: bool,
}

impl VisitMemory {
    /// An empty memory of `cell_mm` cells around the cell holding `(x, y)` (mm).
    pub fn new(cell_mm: f64, x: f64, y: f64) -> Self {
        let c = ((x / cell_mm).floor() as i32, (y / cell_mm).floor() as i32);
        let side = (2 * MARGIN + 1) as usize;
        VisitMemory {
            cell_mm,
            origin: (c.0 - MARGIN, c.1 - MARGIN),
            cols: side,
            rows: side,
            visits: vec![0; side * side],
            marks: vec![0; side * side],
            penalty: vec![0; side * side],
            hardness: vec![0; side * side],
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

    /// The index of `c`, growing the grid (with a margin) when it lies outside.
    fn index_grow(&mut self, c: Cell) -> usize {
        if let Some(i) = self.index(c) {
            return i;
        }
        let c0 = self.origin.0.min(c.0 - MARGIN);
        let r0 = self.origin.1.min(c.1 - MARGIN);
        let c1 = (self.origin.0 + self.cols as i32 - 1).max(c.0 + MARGIN);
        let r1 = (self.origin.1 + self.rows as i32 - 1).max(c.1 + MARGIN);
        let (cols, rows) = ((c1 - c0 + 1) as usize, (r1 - r0 + 1) as usize);
        let mut visits = vec![0; cols * rows];
        let mut marks = vec![0; cols * rows];
        let mut penalty = vec![0; cols * rows];
        let mut hardness = vec![0; cols * rows];
        for r in 0..self.rows {
            for col in 0..self.cols {
                let old = r * self.cols + col;
                let nc = (self.origin.0 + col as i32 - c0) as usize;
                let nr = (self.origin.1 + r as i32 - r0) as usize;
                let new = nr * cols + nc;
                visits[new] = self.visits[old];
                marks[new] = self.marks[old];
                penalty[new] = self.penalty[old];
                hardness[new] = self.hardness[old];
            }
        }
        self.origin = (c0, r0);
        self.cols = cols;
        self.rows = rows;
        self.visits = visits;
        self.marks = marks;
        self.penalty = penalty;
        self.hardness = hardness;
        self.index(c).expect("grown to hold the cell")
    }

    /// Counts one step spent at `(x, y)`, mm.
    pub fn visit(&mut self, x: f64, y: f64) {
        let i = self.index_grow(self.cell_of(x, y));
        self.visits[i] = self.visits[i].saturating_add(1);
    }

    /// Records an obstacle sighting at `(x, y)`, mm.
    pub fn mark(&mut self, x: f64, y: f64) {
        let i = self.index_grow(self.cell_of(x, y));
        self.marks[i] = self.marks[i].saturating_add(1);
    }

    /// Adds `amount` to a cell's cost as a target.
    pub fn penalize(&mut self, c: Cell, amount: u32) {
        let i = self.index_grow(c);
        self.penalty[i] = self.penalty[i].saturating_add(amount);
    }

    /// Adds `amount` to the cost of passing through a cell.
    pub fn harden(&mut self, c: Cell, amount: u32) {
        let i = self.index_grow(c);
        self.hardness[i] = self.hardness[i].saturating_add(amount);
    }

    /// A cell's cost of passing through, on top of one per cell.
    pub fn hardness(&self, c: Cell) -> u32 {
        self.index(c).map_or(0, |i| self.hardness[i])
    }

    /// Steps spent in a cell.
    pub fn visits(&self, c: Cell) -> u32 {
        self.index(c).map_or(0, |i| self.visits[i])
    }

    /// Obstacle sightings in a cell.
    pub fn marks(&self, c: Cell) -> u32 {
        self.index(c).map_or(0, |i| self.marks[i])
    }

    /// A cell's target penalty.
    pub fn penalty(&self, c: Cell) -> u32 {
        self.index(c).map_or(0, |i| self.penalty[i])
    }

    /// Known free: the robot has been there.
    pub fn is_known_free(&self, c: Cell) -> bool {
        self.visits(c) > 0
    }

    /// Unknown: neither visited nor seen as an obstacle.
    pub fn is_unknown(&self, c: Cell) -> bool {
        self.visits(c) == 0 && self.marks(c) == 0
    }

    /// The cheapest target from `from` over the known-free cells (8-connected, no
    /// corner cutting; entering a cell costs 1 plus its hardness): a known-free cell
    /// costs its path cost plus `weights.visit`·visits; a cell never visited but
    /// 4-adjacent to a known-free one (a frontier cell) its path cost, plus
    /// `weights.marked` when it holds at least `weights.min_marks` obstacle sightings
    /// (it may still be passable: a narrow gap's cells hold the gap's edges); all plus
    /// their penalty and `noise()` (≥ 0, the caller's
    /// randomness, drawn once per candidate in a fixed order). The start cell itself is
    /// never chosen. `None` when there is nothing else to go to.
    pub fn plan(
        &self,
        from: Cell,
        weights: &PlanWeights,
        mut noise: impl FnMut() -> f64,
    ) -> Option<Plan> {
        let search = self.search(from)?;
        let mut best: Option<(f64, usize, bool)> = None;
        for (i, &d) in search.dist.iter().enumerate() {
            if d == u32::MAX || i == search.start {
                continue;
            }
            let c = search.cell(i);
            let frontier = !self.is_known_free(c);
            let mut cost = d as f64 + self.penalty(c) as f64 + noise();
            if !frontier {
                cost += weights.visit * self.visits(c) as f64;
            } else if self.marks(c) >= weights.min_marks {
                cost += weights.marked;
            }
            if best.is_none_or(|(b, _, _)| cost < b) {
                best = Some((cost, i, frontier));
            }
        }
        let (cost, target, frontier) = best?;
        Some(Plan {
            target: search.cell(target),
            path: search.path(target),
            cost,
            frontier,
        })
    }

    /// The cheapest path from `from` to `to` over known-free cells (`to` may be a
    /// frontier cell), both ends included; `None` when there is none.
    pub fn path_between(&self, from: Cell, to: Cell) -> Option<Vec<Cell>> {
        let search = self.search(from)?;
        let j = search.index(to)?;
        (search.dist[j] != u32::MAX).then(|| search.path(j))
    }

    /// Dijkstra's search from `from` over known-free cells; frontier cells are reached
    /// but not expanded. Runs on the grid with a one-cell rim, so that frontier cells at
    /// the edge have an index. Ties go by cell index: deterministic.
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
            for (k, &(dx, dy)) in STEPS.iter().enumerate() {
                let n = (c.0 + dx, c.1 + dy);
                let Some(j) = s.index(n) else { continue };
                let nd = d.saturating_add(1 + self.hardness(n));
                if nd >= s.dist[j] {
                    continue;
                }
                if self.is_known_free(n) {
                    // Diagonals only when both orthogonal neighbours are free too.
                    if k >= 4
                        && !(self.is_known_free((c.0 + dx, c.1))
                            && self.is_known_free((c.0, c.1 + dy)))
                    {
                        continue;
                    }
                    s.dist[j] = nd;
                    s.parent[j] = i;
                    queue.push(Reverse((nd, j)));
                } else if k < 4 {
                    s.dist[j] = nd;
                    s.parent[j] = i;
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
        let mut m = VisitMemory::new(50.0, 100.0, 100.0);
        m.visit(100.0, 100.0);
        m.visit(5000.0, -3000.0);
        m.mark(-800.0, 20.0);
        assert_eq!(m.visits((2, 2)), 1);
        assert_eq!(m.visits((100, -60)), 1);
        assert_eq!(m.marks((-16, 0)), 1);
        assert!(m.is_unknown((50, 50)));
    }

    #[test]
    fn plans_to_the_nearest_frontier_around_a_sighting() {
        // A known corridor of cells (0..5, 0); (1, 1) seen as an obstacle.
        let mut m = VisitMemory::new(50.0, 25.0, 25.0);
        for c in 0..5 {
            m.visit(c as f64 * 50.0 + 25.0, 25.0);
        }
        for c in 0..5 {
            if c != 4 {
                m.mark(c as f64 * 50.0 + 25.0, 75.0);
            }
            m.mark(c as f64 * 50.0 + 25.0, -25.0);
        }
        m.mark(-25.0, 25.0);
        // Heavily visited cells, sighted cells dear: only the frontier cells (4, 1) and
        // (5, 0) remain cheap.
        let w = PlanWeights {
            visit: 100.0,
            marked: 100.0,
            min_marks: 1,
        };
        let p = m.plan((0, 0), &w, || 0.0).unwrap();
        assert!(p.frontier);
        assert!(p.target == (5, 0) || p.target == (4, 1), "{p:?}");
        assert_eq!(p.path.first(), Some(&(0, 0)));
        assert_eq!(p.path.len(), 6);
    }
}
