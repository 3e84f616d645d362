//! What the overhead camera tells every robot each tick: where every body is and which bodies
//! have stopped, plus a uniform grid so that "who is within r of me" costs O(neighbours), not O(N).

/// The world's localization for one tick.
#[derive(Clone, Debug, Default, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct Localization {
    /// The tick this snapshot belongs to.
    pub tick: u64,
    /// Position of every body, indexed by robot id (m).
    pub positions: Vec<[f64; 2]>,
    /// Whether each body has stopped (killed or not answering): it stays as an obstacle.
    pub stopped: Vec<bool>,
}

/// A uniform grid over positions for radius queries.
#[derive(Clone, Debug, Default)]
pub struct SpatialGrid {
    cell: f64,
    origin: [f64; 2],
    columns: usize,
    rows: usize,
    /// Robot ids sorted by cell.
    ids: Vec<u32>,
    /// `starts[c]..starts[c + 1]` indexes `ids` for cell `c`.
    starts: Vec<u32>,
    /// Scratch of [`SpatialGrid::rebuild`]: each body's cell ([`OUTSIDE`] if not indexed), then
    /// the next free place of each cell; kept to reuse their memory.
    cell_of_body: Vec<u32>,
    fill: Vec<u32>,
    /// A grid that indexes nothing: see [`SpatialGrid::scanning`].
    scan: bool,
}

/// The cell of a body that is not indexed (a non-finite position).
const OUTSIDE: u32 = u32::MAX;

impl SpatialGrid {
    /// Indexes `positions` with square cells of side `cell` (> 0; use the largest query radius).
    /// Non-finite positions are left out.
    pub fn build(positions: &[[f64; 2]], cell: f64) -> SpatialGrid {
        let mut grid = SpatialGrid::default();
        grid.rebuild(positions, cell);
        grid
    }

    /// A grid that indexes nothing and answers every query by scanning all bodies, in
    /// ascending id order. For a process that asks one or two questions a tick (an agent
    /// process), a scan of N bodies per question is cheaper than indexing N bodies per tick.
    pub fn scanning() -> SpatialGrid {
        SpatialGrid {
            scan: true,
            ..SpatialGrid::default()
        }
    }

    /// Re-indexes `positions`, reusing this grid's buffers (nothing to do for a scanning grid).
    pub fn rebuild(&mut self, positions: &[[f64; 2]], cell: f64) {
        if self.scan {
            return;
        }
        let cell = if cell.is_finite() && cell > 0.0 {
            cell
        } else {
            1.0
        };
        let finite = positions
            .iter()
            .filter(|p| p[0].is_finite() && p[1].is_finite());
        let (mut lo, mut hi) = ([f64::INFINITY; 2], [f64::NEG_INFINITY; 2]);
        for p in finite {
            for a in 0..2 {
                lo[a] = lo[a].min(p[a]);
                hi[a] = hi[a].max(p[a]);
            }
        }
        if lo[0] > hi[0] {
            lo = [0.0; 2];
            hi = [0.0; 2];
        }
        // Cap the grid at about 4 cells per body so that spread-out teams stay cheap.
        let cap = (4 * positions.len()).max(1) as f64;
        let mut cell = cell;
        while ((hi[0] - lo[0]) / cell + 1.0) * ((hi[1] - lo[1]) / cell + 1.0) > cap {
            cell *= 2.0;
        }
        self.cell = cell;
        self.origin = lo;
        self.columns = ((hi[0] - lo[0]) / cell) as usize + 1;
        self.rows = ((hi[1] - lo[1]) / cell) as usize + 1;
        let cells = self.columns * self.rows;
        // A counting sort by cell: each body's cell is computed once.
        let mut cell_of_body = std::mem::take(&mut self.cell_of_body);
        cell_of_body.clear();
        cell_of_body.extend(positions.iter().map(|&p| self.cell_of(p)));
        self.starts.clear();
        self.starts.resize(cells + 1, 0);
        for &c in cell_of_body.iter().filter(|&&c| c != OUTSIDE) {
            self.starts[c as usize + 1] += 1;
        }
        for c in 0..cells {
            self.starts[c + 1] += self.starts[c];
        }
        self.ids.clear();
        self.ids.resize(self.starts[cells] as usize, 0);
        self.fill.clear();
        self.fill.extend_from_slice(&self.starts);
        for (id, &c) in cell_of_body.iter().enumerate() {
            if c != OUTSIDE {
                let slot = &mut self.fill[c as usize];
                self.ids[*slot as usize] = id as u32;
                *slot += 1;
            }
        }
        self.cell_of_body = cell_of_body;
    }

    /// The cell of `p`, or [`OUTSIDE`] for a non-finite position. Every finite position the grid
    /// is built from lies at or beyond the origin, so truncation is the floor here.
    fn cell_of(&self, p: [f64; 2]) -> u32 {
        let cx = (p[0] - self.origin[0]) / self.cell;
        let cy = (p[1] - self.origin[1]) / self.cell;
        if !(cx >= 0.0 && cy >= 0.0) || cx as usize >= self.columns || cy as usize >= self.rows {
            return OUTSIDE;
        }
        (cy as usize * self.columns + cx as usize) as u32
    }

    /// Calls `f(id)` for every indexed body within `radius` of `p` (by `positions`, the slice the
    /// grid was built from), in ascending id order within each cell, cells in row-major order
    /// (a scanning grid: in ascending id order). Callers whose result depends on the order sort.
    pub fn for_each_within(
        &self,
        positions: &[[f64; 2]],
        p: [f64; 2],
        radius: f64,
        mut f: impl FnMut(u32),
    ) {
        if !(p[0].is_finite() && p[1].is_finite()) {
            return;
        }
        let r2 = radius * radius;
        let near = |q: [f64; 2]| (q[0] - p[0]).powi(2) + (q[1] - p[1]).powi(2) <= r2;
        if self.scan {
            // A non-finite position is never near.
            for (id, &q) in positions.iter().enumerate() {
                if near(q) {
                    f(id as u32);
                }
            }
            return;
        }
        if self.columns == 0 {
            return;
        }
        let span = |v: f64, o: f64, n: usize| {
            let lo = ((v - radius - o) / self.cell).floor().max(0.0) as usize;
            let hi = ((v + radius - o) / self.cell).floor();
            if hi < 0.0 {
                (1, 0)
            } else {
                (lo, (hi as usize).min(n - 1))
            }
        };
        let (x0, x1) = span(p[0], self.origin[0], self.columns);
        let (y0, y1) = span(p[1], self.origin[1], self.rows);
        for cy in y0..=y1.min(self.rows.saturating_sub(1)) {
            for cx in x0..=x1 {
                let c = cy * self.columns + cx;
                for &id in &self.ids[self.starts[c] as usize..self.starts[c + 1] as usize] {
                    if near(positions[id as usize]) {
                        f(id);
                    }
                }
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn grid_finds_exactly_the_bodies_in_range() {
        let mut s = 7u64;
        let mut next = || {
            s = s
                .wrapping_mul(6364136223846793005)
                .wrapping_add(1442695040888963407);
            (s >> 11) as f64 / (1u64 << 53) as f64
        };
        let mut pts: Vec<[f64; 2]> = (0..300)
            .map(|_| [next() * 50.0 - 25.0, next() * 20.0])
            .collect();
        // A body the camera lost is in no one's range.
        pts[3] = [f64::NAN, 0.0];
        let grid = SpatialGrid::build(&pts, 1.5);
        let mut scan = SpatialGrid::scanning();
        scan.rebuild(&pts, 1.5);
        for (i, p) in pts.iter().enumerate().step_by(7) {
            for r in [0.5, 1.5, 4.0] {
                let mut scanned = Vec::new();
                scan.for_each_within(&pts, *p, r, |id| scanned.push(id));
                let mut got = Vec::new();
                grid.for_each_within(&pts, *p, r, |id| got.push(id));
                got.sort();
                assert_eq!(
                    got, scanned,
                    "body {i}, radius {r}: the scan is in id order"
                );
                let want: Vec<u32> = (0..pts.len() as u32)
                    .filter(|&j| {
                        let q = pts[j as usize];
                        (q[0] - p[0]).powi(2) + (q[1] - p[1]).powi(2) <= r * r
                    })
                    .collect();
                assert_eq!(got, want, "body {i}, radius {r}");
            }
        }
    }
}
