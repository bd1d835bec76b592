//! The likelihood field the scan matchers score against: for each cell, how close it is to an
//! occupied cell of the map, exp(−d² / 2σ²), with d the distance to the nearest occupied cell
//! (Thrun, Burgard & Fox, *Probabilistic Robotics*, §6.4). A pyramid of block maxima over it gives
//! the upper bounds of the branch-and-bound search (Olson 2009).
//!
//! The field grows in place: a cell that becomes occupied stamps its kernel (values only rise). A
//! cell that stops being occupied (a teammate that drove away) leaves its stamp until the next
//! rebuild, which the SLAM front end asks for every few scans.

use crate::grid::{CellState, GridGeometry, OccupancyGrid};
use crate::numeric::floor_i32;
use crate::slam::shifted_sum::{Cells, Grid, bound_sum, shifted_sum};

/// A likelihood field over a map's geometry, with its max pyramid.
#[derive(Debug, Clone)]
pub struct LikelihoodField {
    geometry: GridGeometry,
    sigma_cells: f64,
    /// The kernel row by row: its offset dy, its first dx, and its values from there on.
    kernel: Vec<(i32, i32, Vec<f32>)>,
    stamped: Vec<bool>,
    /// The indices of the stamped cells, in the order stamped: what a growth carries over.
    stamped_cells: Vec<usize>,
    /// Level 0 is the field itself; level k holds the maximum over blocks of 2^k × 2^k cells.
    levels: Vec<Level>,
    /// When frozen: level k holds, for every cell (c, r) from −(2^k − 1), the maximum over
    /// [c, c + 2^k) × [r, r + 2^k) (Cartographer's precomputation grids): one look-up per bound.
    /// In fixed point ([`bound_units`]), rounded up: half the memory of the field's own values,
    /// which a global search over a big map reads all over (its time goes in waiting for them).
    sliding: Option<Vec<Level<i16>>>,
    /// The buffers dropped by the last rebuild, for the next freeze to fill instead of
    /// allocating (a SLAM front end's local map is rebuilt and frozen every few scans).
    spare: Vec<Vec<i16>>,
}

#[derive(Debug, Clone)]
struct Level<T = f32> {
    width: usize,
    height: usize,
    values: Vec<T>,
}

/// Bound units per unit of the field: a power of two, so that a sum of units scales to the
/// field's units exactly; 2^14 holds the field's values (at most 1, and at least the free-space
/// penalty, above −2) in an i16.
const BOUND_UNITS: f32 = 16384.0;

/// `v` in bound units, rounded up (a bound stays a bound).
#[inline]
fn bound_units(v: f32) -> i16 {
    debug_assert!(
        v.abs() < 2.0,
        "field value {v} outside the bound units' range"
    );
    // Rounded up by hand: `f32::ceil` is a call to libm's without SSE4.1 (the baseline target),
    // which took half of a freeze. Truncation rounds towards 0, so up only above 0.
    let units = v * BOUND_UNITS;
    let truncated = units as i32;
    (truncated + i32::from(units > truncated as f32)) as i16
}

impl LikelihoodField {
    /// An empty field (no occupied cell) over `geometry`, with a kernel of `sigma_cells` and a
    /// pyramid of `depth` levels above the field.
    pub fn new(geometry: GridGeometry, sigma_cells: f64, depth: usize) -> Self {
        let len = geometry.len();
        let mut field = Self::unpooled(
            geometry,
            sigma_cells,
            depth,
            vec![0.0; len],
            vec![false; len],
        );
        for level in &mut field.levels[1..] {
            level.values = vec![0.0; level.width * level.height];
        }
        field
    }

    /// A field whose level 0 is `base` and whose `stamped` cells are stamped into it, with the
    /// pyramid above left empty for [`Self::pool_levels`] to fill (zeroing it first would be a
    /// pass over the whole field for nothing).
    fn unpooled(
        geometry: GridGeometry,
        sigma_cells: f64,
        depth: usize,
        base: Vec<f32>,
        stamped: Vec<bool>,
    ) -> Self {
        debug_assert_eq!(base.len(), geometry.len());
        let radius = (3.0 * sigma_cells).ceil() as i32;
        // Row by row: each row of a disc is one run of cells.
        let mut kernel: Vec<(i32, i32, Vec<f32>)> = Vec::new();
        for dy in -radius..=radius {
            let run: Vec<(i32, f32)> = (-radius..=radius)
                .filter_map(|dx| {
                    let d2 = (dx * dx + dy * dy) as f64;
                    (d2 <= (radius * radius) as f64)
                        .then(|| (dx, (-d2 / (2.0 * sigma_cells * sigma_cells)).exp() as f32))
                })
                .collect();
            if let Some(&(first, _)) = run.first() {
                kernel.push((dy, first, run.into_iter().map(|(_, v)| v).collect()));
            }
        }
        let mut base = Some(base);
        let levels = (0..=depth)
            .map(|k| Level {
                width: geometry.width().div_ceil(1 << k),
                height: geometry.height().div_ceil(1 << k),
                values: base.take().unwrap_or_default(),
            })
            .collect();
        Self {
            geometry,
            sigma_cells,
            kernel,
            stamped,
            stamped_cells: Vec::new(),
            levels,
            sliding: None,
            spare: Vec::new(),
        }
    }

    /// The field of every occupied cell of `map`.
    pub fn of_map(map: &OccupancyGrid, sigma_cells: f64, depth: usize) -> Self {
        let len = map.geometry().len();
        let mut field = Self::unpooled(
            *map.geometry(),
            sigma_cells,
            depth,
            vec![0.0; len],
            vec![false; len],
        );
        field.stamp_all(map);
        field
    }

    /// The geometry (the map's).
    pub fn geometry(&self) -> &GridGeometry {
        &self.geometry
    }

    /// The kernel width σ in cells.
    pub fn sigma_cells(&self) -> f64 {
        self.sigma_cells
    }

    /// Levels above the field.
    pub fn depth(&self) -> usize {
        self.levels.len() - 1
    }

    /// Recomputes everything from `map` (same geometry).
    pub fn rebuild(&mut self, map: &OccupancyGrid) {
        assert_eq!(
            map.geometry(),
            &self.geometry,
            "field and map share a geometry"
        );
        let frozen = match self.sliding.take() {
            Some(levels) => {
                self.spare.extend(levels.into_iter().map(|l| l.values));
                true
            }
            None => false,
        };
        self.levels[0].values.fill(0.0);
        self.stamped.fill(false);
        self.stamped_cells.clear();
        self.stamp_all(map);
        if frozen {
            self.freeze();
        }
    }

    /// Stamps every occupied cell of `map` into an empty field and pools the pyramid.
    fn stamp_all(&mut self, map: &OccupancyGrid) {
        let (w, h) = (self.geometry.width(), self.geometry.height());
        let base = &mut self.levels[0].values;
        for i in 0..map.geometry().len() {
            if map.state(i) != CellState::Occupied {
                continue;
            }
            self.stamped[i] = true;
            self.stamped_cells.push(i);
            stamp_rows(base, (w, h), &self.kernel, (i % w, i / w));
        }
        self.pool_levels();
    }

    /// This field carried onto `map`, the map it was made for as it is now, grown or not: the
    /// same resolution, old cells at their world positions (the origin moved by whole cells). Old
    /// values move with their cells, the stamps that the old edge clipped are made whole, and the
    /// stamps of cells that are no longer occupied are taken out, so that the field equals
    /// [`Self::of_map`] of `map` once [`Self::update`] has brought in the cells that became
    /// occupied since the last update. A map that a robot's scans grow keeps most of its walls:
    /// stamping them all again at each growth of a SLAM front end's local maps was 17 % of
    /// Edmonton's instructions. `None` when `map` is no such map.
    pub fn carried_onto(&self, map: &OccupancyGrid) -> Option<Self> {
        let (old, new) = (&self.geometry, map.geometry());
        let corner = new.to_cell_coords(&old.from_cell_coords(0.0, 0.0));
        let (dc, dr) = (corner.0.round(), corner.1.round());
        let whole = (corner.0 - dc).abs() < 1e-6 && (corner.1 - dr).abs() < 1e-6;
        if old.resolution() != new.resolution()
            || !old.is_axis_aligned()
            || !new.is_axis_aligned()
            || !whole
            || dc < 0.0
            || dr < 0.0
        {
            return None;
        }
        let (dc, dr) = (dc as usize, dr as usize);
        let (w, h) = (old.width(), old.height());
        let (nw, nh) = (new.width(), new.height());
        if dc + w > nw || dr + h > nh {
            return None;
        }
        let placement = Placement {
            width: w,
            to: (nw, nh),
            at: (dc, dr),
        };
        let mut grown = Self::unpooled(
            *new,
            self.sigma_cells,
            self.depth(),
            placement.placed(&self.levels[0].values, 0.0),
            placement.placed(&self.stamped, false),
        );
        let reach = self
            .kernel
            .first()
            .map_or(0, |row| row.0.unsigned_abs() as usize);
        let near_edge =
            |c: usize, r: usize| c < reach || r < reach || c + reach >= w || r + reach >= h;
        // Each stamped cell where it lands, whether it is still a wall, and whether the old edge
        // clipped its stamp.
        let mut stale = Vec::new();
        let mut clipped = Vec::new();
        for &i in &self.stamped_cells {
            let (c, r) = (i % w, i / w);
            let (nc, nr) = (c + dc, r + dr);
            let moved = nr * nw + nc;
            if map.state(moved) != CellState::Occupied {
                grown.stamped[moved] = false;
                stale.push((nc, nr));
                continue;
            }
            grown.stamped_cells.push(moved);
            if near_edge(c, r) {
                clipped.push((nc, nr));
            }
        }
        // Cells within `reach` of (c, r) on each axis, clipped to the grown field.
        let around = |(c, r): (usize, usize), reach: usize| {
            let cols = c.saturating_sub(reach)..(c + reach + 1).min(nw);
            (r.saturating_sub(reach)..(r + reach + 1).min(nh))
                .flat_map(move |y| cols.clone().map(move |x| y * nw + x))
        };
        // A stale stamp reached `reach` cells: those cells are cleared, and the stamps of the
        // walls within twice that, which are all that reach them, made again.
        for &cell in &stale {
            for i in around(cell, reach) {
                grown.levels[0].values[i] = 0.0;
            }
        }
        let mut restamp: Vec<(usize, usize)> = stale
            .iter()
            .flat_map(|&cell| around(cell, 2 * reach))
            .filter(|&i| grown.stamped[i])
            .map(|i| (i % nw, i / nw))
            .chain(clipped)
            .collect();
        restamp.sort_unstable();
        restamp.dedup();
        for cell in restamp {
            stamp_rows(&mut grown.levels[0].values, (nw, nh), &grown.kernel, cell);
        }
        grown.pool_levels();
        Some(grown)
    }

    /// Brings in the cells of `map` at `indices` that are occupied and not yet stamped.
    pub fn update(&mut self, map: &OccupancyGrid, indices: &[usize]) {
        for &i in indices {
            if !self.stamped[i] && map.state(i) == CellState::Occupied {
                self.stamp(i);
            }
        }
    }

    fn stamp(&mut self, index: usize) {
        self.stamped[index] = true;
        self.stamped_cells.push(index);
        let (c, r) = self.geometry.col_row(index);
        let (w, h) = (self.geometry.width() as i32, self.geometry.height() as i32);
        let (c, r) = (c as i32, r as i32);
        let (base, upper) = self.levels.split_at_mut(1);
        let base = &mut base[0];
        let cells = self.kernel.iter().flat_map(|(dy, first, values)| {
            (*first..).zip(values).map(move |(dx, &v)| (dx, *dy, v))
        });
        for (dx, dy, v) in cells {
            let (x, y) = (c + dx, r + dy);
            if x < 0 || y < 0 || x >= w || y >= h {
                continue;
            }
            let i = (y * w + x) as usize;
            if base.values[i] >= v {
                continue;
            }
            base.values[i] = v;
            // A frozen field that is still stamped (a SLAM front end's local map) keeps its
            // window maxima exact: every window holding (x, y) rises to v, those starting at
            // x − 2^k + 1 … x, which level k stores from index x on.
            if let Some(sliding) = &mut self.sliding {
                let q = bound_units(v);
                for (k, level) in sliding.iter_mut().enumerate().skip(1) {
                    let span = 1usize << k;
                    let (x, y) = (x as usize, y as usize);
                    for row in level.values[y * level.width..(y + span) * level.width]
                        .chunks_exact_mut(level.width)
                    {
                        for value in &mut row[x..x + span] {
                            *value = (*value).max(q);
                        }
                    }
                }
            }
            for (k, level) in upper.iter_mut().enumerate() {
                let shift = k + 1;
                let j = (y as usize >> shift) * level.width + (x as usize >> shift);
                if level.values[j] < v {
                    level.values[j] = v;
                } else {
                    break;
                }
            }
        }
    }

    /// Sets every cell that `map` knows as free and that lies farther than about `beyond` kernel
    /// widths from any wall to −`penalty`, and rebuilds the pyramid. Scores then count a point landing in
    /// known free space against a pose (what map alignment needs: a wall of one map across the
    /// other's free space contradicts it), while unknown space stays neutral. Incremental updates
    /// are not possible after this.
    pub fn penalise_free(&mut self, map: &OccupancyGrid, penalty: f32, beyond: f64) {
        assert_eq!(
            map.geometry(),
            &self.geometry,
            "field and map share a geometry"
        );
        let far = (-0.5 * beyond * beyond).exp() as f32;
        let base = &mut self.levels[0].values;
        for (i, v) in base.iter_mut().enumerate() {
            if *v < far && map.state(i) == CellState::Free {
                *v = -penalty;
            }
        }
        self.sliding = None;
        self.pool_levels();
    }

    /// Every level of the block pyramid from the one below: a block's maximum over its four
    /// quarters, cells past the field's edge reading 0 (what a stamp-maintained pyramid holds:
    /// values only rose from 0 there).
    fn pool_levels(&mut self) {
        // The larger of each pair of rows first, then of each pair of cells in it: two passes
        // that vectorise, where taking the four cells of each block at once did not (it was an
        // eighth of Edmonton's instructions). The same maxima, in another order.
        let mut pair = Vec::new();
        for k in 1..self.levels.len() {
            let (lower, upper) = self.levels.split_at_mut(k);
            let below = &lower[k - 1];
            let level = &mut upper[0];
            // Written afresh, each value once (a rebuild keeps the buffer).
            let mut values = std::mem::take(&mut level.values);
            values.clear();
            values.reserve(level.width * level.height);
            let mut rows = below.values.chunks_exact(below.width);
            for _ in 0..level.height {
                // Level k has half as many rows as level k − 1, rounded up: each row pools a pair
                // of rows, the last maybe one, with 0 for the row past the edge.
                let first = rows.next().expect("a row below each pooled row");
                pair.clear();
                match rows.next() {
                    Some(second) => pair.extend(first.iter().zip(second).map(|(a, b)| a.max(*b))),
                    None => pair.extend(first.iter().map(|a| a.max(0.0))),
                }
                values.extend(pair.chunks_exact(2).map(|p| p[0].max(p[1])));
                // A cell past the edge (a short last pair) reads 0.
                if pair.len() % 2 == 1 {
                    values.push(pair[pair.len() - 1].max(0.0));
                }
            }
            debug_assert_eq!(values.len(), level.width * level.height);
            level.values = values;
        }
    }

    /// The field at cell (col, row), 0 outside.
    #[inline]
    pub fn at(&self, col: i32, row: i32) -> f32 {
        let level = &self.levels[0];
        if col < 0 || row < 0 || col as usize >= level.width || row as usize >= level.height {
            return 0.0;
        }
        level.values[row as usize * level.width + col as usize]
    }

    /// Precomputes the exact window maxima of every level (map alignment and loop closure search
    /// one field many times); [`Self::bound`] then costs one look-up. Stamps keep them exact
    /// (each costs up to 4^k updates per level k); a rebuild computes them again.
    pub fn freeze(&mut self) {
        let (w, h) = (self.geometry.width(), self.geometry.height());
        let mut spare = std::mem::take(&mut self.spare);
        // Only a field frozen before (and rebuilt since) keeps a spare for next time.
        let recycling = !spare.is_empty();
        let mut reuse = || {
            let mut v = spare.pop().unwrap_or_default();
            v.clear();
            v
        };
        let mut levels: Vec<Level<i16>> = Vec::with_capacity(self.levels.len());
        levels.push(Level {
            width: 0,
            height: 0,
            values: Vec::new(),
        });
        // The field in bound units: rounding each value up is rounding each maximum up.
        let mut field = reuse();
        field.extend(self.levels[0].values.iter().map(|&v| bound_units(v)));
        // Every value below is pushed once, in order: no buffer is zeroed first.
        let mut rows = reuse();
        for k in 1..self.levels.len() {
            // Level k at x is the larger of level k − 1 at x and at x + half, on each axis: a row
            // pass, then a column pass, over rows that level k − 1 stores from −(half − 1) on
            // (index i at level k is index i − half there, and index i for x + half).
            let half = 1usize << (k - 1);
            let pad = 2 * half - 1;
            let (below, below_width, below_height) = if k == 1 {
                (&field[..], w, h)
            } else {
                let l = &levels[k - 1];
                (&l.values[..l.width * l.height], l.width, l.height)
            };
            let (lw, lh) = (w + pad, h + pad);
            rows.clear();
            rows.reserve(lw * below_height);
            for row in below.chunks_exact(below_width) {
                // Three runs, so that each loop vectorises: no left neighbour, both, no right
                // one (outside the field counts as 0).
                rows.extend(row[..half].iter().map(|r| (*r).max(0)));
                rows.extend(row.iter().zip(&row[half..]).map(|(l, r)| (*l).max(*r)));
                rows.extend(row[row.len() - half..].iter().map(|l| (*l).max(0)));
            }
            debug_assert_eq!(rows.len(), lw * below_height);
            let mut values = reuse();
            values.reserve(lw * lh + 1);
            for j in 0..lh {
                let lower = j.checked_sub(half).map(|r| &rows[r * lw..(r + 1) * lw]);
                let upper = (j < below_height).then(|| &rows[j * lw..(j + 1) * lw]);
                match (lower, upper) {
                    (Some(a), Some(b)) => values.extend(a.iter().zip(b).map(|(x, y)| (*x).max(*y))),
                    // Outside the field counts as 0, as in [`Self::bound`]'s look-ups.
                    (Some(a), None) | (None, Some(a)) => {
                        values.extend(a.iter().map(|x| (*x).max(0)));
                    }
                    (None, None) => values.extend(std::iter::repeat_n(0, lw)),
                }
            }
            // The value past the last that the eight-wide sums read (never counted).
            values.push(0);
            levels.push(Level {
                width: lw,
                height: lh,
                values,
            });
        }
        if recycling {
            spare.push(rows);
            spare.push(field);
            self.spare = spare;
        }
        self.sliding = Some(levels);
    }

    /// Whether [`Self::freeze`]'s window maxima are held.
    pub fn is_frozen(&self) -> bool {
        self.sliding.is_some()
    }

    /// Drops [`Self::freeze`]'s window maxima (they take a field's memory once per level), back to
    /// the block pyramid's looser bounds.
    pub fn thaw(&mut self) {
        self.sliding = None;
    }

    /// An upper bound of the field over the cells (col..col + 2^k, row..row + 2^k).
    #[inline]
    pub fn bound(&self, k: usize, col: i32, row: i32) -> f32 {
        if k == 0 {
            return self.at(col, row);
        }
        if let Some(levels) = &self.sliding {
            let level = &levels[k];
            let pad = (1i32 << k) - 1;
            let (i, j) = (col + pad, row + pad);
            if i < 0 || j < 0 || i as usize >= level.width || j as usize >= level.height {
                return 0.0;
            }
            return f32::from(level.values[j as usize * level.width + i as usize]) / BOUND_UNITS;
        }
        let level = &self.levels[k];
        let span = (1i32 << k) - 1;
        let (c0, c1) = (col >> k, (col + span) >> k);
        let (r0, r1) = (row >> k, (row + span) >> k);
        let get = |c: i32, r: i32| -> f32 {
            if c < 0 || r < 0 || c as usize >= level.width || r as usize >= level.height {
                0.0
            } else {
                level.values[r as usize * level.width + c as usize]
            }
        };
        let mut m = get(c0, r0);
        if c1 != c0 {
            m = m.max(get(c1, r0));
        }
        if r1 != r0 {
            m = m.max(get(c0, r1));
            if c1 != c0 {
                m = m.max(get(c1, r1));
            }
        }
        m
    }

    /// The sum of [`Self::bound`] at level `k` over `cells` shifted by (dx, dy): the inner loop of
    /// the branch-and-bound search, with the level looked up once instead of per cell.
    pub fn bound_sum(&self, k: usize, cells: &Cells, dx: i32, dy: i32) -> f32 {
        match (k, &self.sliding) {
            (0, _) => {
                let level = &self.levels[0];
                let grid = Grid {
                    values: &level.values,
                    width: level.width,
                    height: level.height,
                };
                shifted_sum(grid, cells, dx, dy)
            }
            (_, Some(levels)) => {
                let (level, pad) = (&levels[k], (1i32 << k) - 1);
                let grid = Grid {
                    values: &level.values,
                    width: level.width,
                    height: level.height,
                };
                // Exact while the sum's units fit f32's mantissa (2^24: a thousand points).
                bound_sum(grid, cells, dx + pad, dy + pad) as f32 / BOUND_UNITS
            }
            (_, None) => cells
                .iter()
                .map(|(c, r)| self.bound(k, c + dx, r + dy))
                .sum(),
        }
    }

    /// The field interpolated bilinearly between cell centres at continuous cell coordinates
    /// (the cell (c, r) spans [c, c + 1) × [r, r + 1)), with its gradient per cell.
    pub fn interpolate(&self, u: f64, v: f64) -> (f64, f64, f64) {
        let (x, y) = (u - 0.5, v - 0.5);
        let (c, r) = (floor_i32(x), floor_i32(y));
        let (fx, fy) = (x - f64::from(c), y - f64::from(r));
        let v00 = self.at(c, r) as f64;
        let v10 = self.at(c + 1, r) as f64;
        let v01 = self.at(c, r + 1) as f64;
        let v11 = self.at(c + 1, r + 1) as f64;
        let value = (1.0 - fy) * ((1.0 - fx) * v00 + fx * v10) + fy * ((1.0 - fx) * v01 + fx * v11);
        let du = (1.0 - fy) * (v10 - v00) + fy * (v11 - v01);
        let dv = (1.0 - fx) * (v01 - v00) + fx * (v11 - v10);
        (value, du, dv)
    }
}

/// Where a grid `width` cells wide lies in a larger one of `to` (columns, rows): its cell (0, 0)
/// at `at`.
struct Placement {
    width: usize,
    to: (usize, usize),
    at: (usize, usize),
}

impl Placement {
    /// The larger grid's cells: `cells` (the smaller grid's, row by row) in place, `fill` around
    /// them, each written once.
    fn placed<T: Copy>(&self, cells: &[T], fill: T) -> Vec<T> {
        let ((nw, nh), (dc, dr)) = (self.to, self.at);
        let mut out = Vec::with_capacity(nw * nh);
        out.resize(dr * nw, fill);
        for row in cells.chunks_exact(self.width) {
            out.resize(out.len() + dc, fill);
            out.extend_from_slice(row);
            out.resize(out.len() + nw - dc - self.width, fill);
        }
        out.resize(nw * nh, fill);
        out
    }
}

/// Raises the field `base` (`width × height` cells) to `kernel` centred on cell `(col, row)`,
/// row by row, each row clipped to the field once.
fn stamp_rows(
    base: &mut [f32],
    (width, height): (usize, usize),
    kernel: &[(i32, i32, Vec<f32>)],
    (col, row): (usize, usize),
) {
    let (w, h) = (width as i32, height as i32);
    let (c, r) = (col as i32, row as i32);
    for (dy, dx, values) in kernel {
        let y = r + dy;
        if y < 0 || y >= h {
            continue;
        }
        let (x0, x1) = ((c + dx).max(0), (c + dx + values.len() as i32).min(w));
        if x0 >= x1 {
            continue;
        }
        let start = (y * w) as usize;
        let from = (x0 - (c + dx)) as usize;
        for (cell, v) in base[start + x0 as usize..start + x1 as usize]
            .iter_mut()
            .zip(&values[from..])
        {
            *cell = cell.max(*v);
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::pose::pose;
    use rand::{RngExt, SeedableRng};

    fn random_map(seed: u64, w: usize, h: usize) -> OccupancyGrid {
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(seed);
        let geo = GridGeometry::new(0.05, pose(0.0, 0.0, 0.0), w, h).unwrap();
        let states: Vec<CellState> = (0..w * h)
            .map(|_| {
                if rng.random_bool(0.02) {
                    CellState::Occupied
                } else {
                    CellState::Free
                }
            })
            .collect();
        OccupancyGrid::from_states(geo, &states)
    }

    /// Asserts that `a` and `b` bound alike at every level up to `depth`, for every window that
    /// starts among `cols × rows`.
    fn assert_same_bounds(
        a: &LikelihoodField,
        b: &LikelihoodField,
        depth: usize,
        (cols, rows): (std::ops::Range<i32>, std::ops::Range<i32>),
        case: &str,
    ) {
        for k in 0..=depth {
            for r in rows.clone() {
                for c in cols.clone() {
                    assert_eq!(
                        a.bound(k, c, r),
                        b.bound(k, c, r),
                        "{case}, level {k}, ({c}, {r})"
                    );
                }
            }
        }
    }

    #[test]
    fn field_is_the_kernel_of_the_nearest_wall() {
        let map = random_map(3, 40, 30);
        let field = LikelihoodField::of_map(&map, 1.0, 3);
        let walls: Vec<(i32, i32)> = (0..map.geometry().len())
            .filter(|i| map.state(*i) == CellState::Occupied)
            .map(|i| {
                let (c, r) = map.geometry().col_row(i);
                (c as i32, r as i32)
            })
            .collect();
        for r in 0..30 {
            for c in 0..40 {
                let d2 = walls
                    .iter()
                    .map(|(x, y)| (x - c) * (x - c) + (y - r) * (y - r))
                    .min()
                    .unwrap();
                let expected = if d2 <= 9 {
                    (-(d2 as f64) / 2.0).exp()
                } else {
                    0.0
                };
                assert!((field.at(c, r) as f64 - expected).abs() < 1e-6);
            }
        }
    }

    #[test]
    fn bounds_are_upper_bounds_and_tight_at_the_block_maximum() {
        for seed in 0..5 {
            let map = random_map(seed, 37, 29);
            let field = LikelihoodField::of_map(&map, 1.5, 3);
            for k in 1..=3 {
                let span = 1 << k;
                for r in -span..30 {
                    for c in -span..38 {
                        let mut best = 0.0f32;
                        for y in r..r + span {
                            for x in c..c + span {
                                best = best.max(field.at(x, y));
                            }
                        }
                        let b = field.bound(k, c, r);
                        assert!(b >= best, "bound {b} below {best} at level {k} ({c},{r})");
                    }
                }
            }
        }
    }

    #[test]
    fn penalised_free_space_keeps_bounds_upper_bounds() {
        let map = random_map(8, 45, 33);
        let mut field = LikelihoodField::of_map(&map, 1.0, 3);
        field.penalise_free(&map, 0.5, 2.0);
        assert!((0..33).any(|r| (0..45).any(|c| field.at(c, r) == -0.5)));
        for k in 1..=3 {
            let span = 1 << k;
            for r in -span..34 {
                for c in -span..46 {
                    let mut best = f32::NEG_INFINITY;
                    for y in r..r + span {
                        for x in c..c + span {
                            best = best.max(field.at(x, y));
                        }
                    }
                    assert!(field.bound(k, c, r) >= best);
                }
            }
        }
    }

    #[test]
    fn a_frozen_field_stamped_afterwards_keeps_exact_window_maxima() {
        for seed in 0..6 {
            // Half the walls before freezing, the other half stamped one by one after it.
            let full = random_map(seed, 37, 29);
            let geo = *full.geometry();
            let early: Vec<CellState> = (0..geo.len())
                .map(|i| match full.state(i) {
                    CellState::Occupied if i % 2 == 0 => CellState::Occupied,
                    _ => CellState::Free,
                })
                .collect();
            let mut field =
                LikelihoodField::of_map(&OccupancyGrid::from_states(geo, &early), 1.0, 4);
            field.freeze();
            let late: Vec<usize> = (0..geo.len()).filter(|i| i % 2 == 1).collect();
            field.update(&full, &late);
            let mut fresh = LikelihoodField::of_map(&full, 1.0, 4);
            fresh.freeze();
            assert_same_bounds(
                &field,
                &fresh,
                4,
                (-18..40, -18..32),
                &format!("seed {seed}"),
            );
        }
    }

    #[test]
    fn bound_units_round_up_as_ceil_does() {
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(2);
        let edges = [
            0.0f32,
            -0.0,
            1.0,
            -1.0,
            0.5,
            -0.5,
            1e-9,
            -1e-9,
            1.0 / BOUND_UNITS,
        ];
        let drawn = (0..10_000).map(|_| rng.random_range(-1.9f32..1.9));
        for v in edges.into_iter().chain(drawn) {
            assert_eq!(bound_units(v), (v * BOUND_UNITS).ceil() as i16, "{v}");
        }
    }

    #[test]
    fn frozen_bounds_are_the_window_maxima_rounded_up_to_a_bound_unit() {
        let map = random_map(4, 41, 27);
        let mut field = LikelihoodField::of_map(&map, 1.0, 4);
        field.penalise_free(&map, 0.5, 2.0);
        field.freeze();
        for k in 1..=4 {
            let span = 1 << k;
            for r in -span - 2..30 {
                for c in -span - 2..44 {
                    let mut best = f32::NEG_INFINITY;
                    for y in r..r + span {
                        for x in c..c + span {
                            best = best.max(field.at(x, y));
                        }
                    }
                    let rounded_up = (best * BOUND_UNITS).ceil() / BOUND_UNITS;
                    assert_eq!(field.bound(k, c, r), rounded_up, "level {k} at ({c}, {r})");
                }
            }
        }
    }

    #[test]
    fn a_frozen_levels_sum_bounds_every_shift_of_its_block_within_a_unit_a_cell() {
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(12);
        for seed in 0..4 {
            let map = random_map(seed, 43, 31);
            let mut field = LikelihoodField::of_map(&map, 1.0, 4);
            field.penalise_free(&map, 0.5, 2.0);
            field.freeze();
            let cells: Cells = (0..37)
                .map(|_| (rng.random_range(-5..48), rng.random_range(-5..36)))
                .collect();
            for k in 1..=4 {
                let span = 1i32 << k;
                for _ in 0..40 {
                    let (dx, dy) = (rng.random_range(-20..20), rng.random_range(-20..20));
                    let bound = field.bound_sum(k, &cells, dx, dy);
                    let mut best = f32::NEG_INFINITY;
                    for oy in 0..span {
                        for ox in 0..span {
                            best = best.max(field.bound_sum(0, &cells, dx + ox, dy + oy));
                        }
                    }
                    assert!(
                        bound >= best,
                        "seed {seed}, level {k}: {bound} below {best}"
                    );
                    // Each cell's bound is its window maximum rounded up by less than a unit.
                    let maxima: f32 = cells
                        .iter()
                        .map(|(c, r)| {
                            let (c, r) = (c + dx, r + dy);
                            (0..span * span)
                                .map(|i| field.at(c + i % span, r + i / span))
                                .fold(f32::NEG_INFINITY, f32::max)
                        })
                        .sum();
                    let slack = cells.len() as f32 / BOUND_UNITS;
                    assert!(
                        bound >= maxima - 1e-5 && bound <= maxima + slack + 1e-5,
                        "seed {seed}, level {k}: {bound} against the window maxima's {maxima}"
                    );
                }
            }
        }
    }

    #[test]
    fn incremental_updates_equal_a_rebuild() {
        // Odd sides: the pyramid's last blocks reach past the edge.
        let map = random_map(11, 51, 47);
        let mut field = LikelihoodField::new(*map.geometry(), 1.0, 2);
        let all: Vec<usize> = (0..map.geometry().len()).collect();
        for chunk in all.chunks(97) {
            field.update(&map, chunk);
        }
        let fresh = LikelihoodField::of_map(&map, 1.0, 2);
        for r in -2..53 {
            for c in -2..53 {
                assert_eq!(field.at(c, r), fresh.at(c, r));
            }
        }
        // The rebuild pools its pyramid once; the updates raised it stamp by stamp.
        assert_same_bounds(&field, &fresh, 2, (-4..54, -4..54), "updates");
    }

    /// `map` grown by `(left, bottom, right, top)` cells, the new cells occupied at random and
    /// `changed` old cells at random made occupied or free; also the indices of every cell that
    /// became occupied.
    fn grown_map(
        map: &OccupancyGrid,
        (left, bottom, right, top): (usize, usize, usize, usize),
        changed: usize,
        rng: &mut rand_chacha::ChaCha8Rng,
    ) -> (OccupancyGrid, Vec<usize>) {
        let geo = map.geometry();
        let res = geo.resolution();
        let (w, h) = (geo.width() + left + right, geo.height() + bottom + top);
        let origin = pose(-(left as f64) * res, -(bottom as f64) * res, 0.0);
        let grown_geo = GridGeometry::new(res, origin, w, h).unwrap();
        let mut states = vec![CellState::Unknown; w * h];
        for i in 0..geo.len() {
            let (c, r) = geo.col_row(i);
            states[(r + bottom) * w + c + left] = map.state(i);
        }
        for (i, state) in states.iter_mut().enumerate() {
            let (c, r) = (i % w, i / w);
            let old =
                c >= left && c < left + geo.width() && r >= bottom && r < bottom + geo.height();
            if !old && rng.random_bool(0.03) {
                *state = CellState::Occupied;
            }
        }
        for _ in 0..changed {
            let (c, r) = (
                rng.random_range(0..geo.width()),
                rng.random_range(0..geo.height()),
            );
            states[(r + bottom) * w + c + left] = if rng.random_bool(0.5) {
                CellState::Occupied
            } else {
                CellState::Free
            };
        }
        let grown = OccupancyGrid::from_states(grown_geo, &states);
        let became: Vec<usize> = (0..grown_geo.len())
            .filter(|&i| {
                let (c, r) = (i % w, i / w);
                let was = c >= left
                    && c < left + geo.width()
                    && r >= bottom
                    && r < bottom + geo.height()
                    && map.state((r - bottom) * geo.width() + c - left) == CellState::Occupied;
                grown.state(i) == CellState::Occupied && !was
            })
            .collect();
        (grown, became)
    }

    #[test]
    fn a_field_carried_onto_its_changed_or_grown_map_equals_that_maps_own() {
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(7);
        for seed in 0..24 {
            let (w, h) = (rng.random_range(9..40), rng.random_range(9..40));
            let map = random_map(100 + seed, w, h);
            let sigma = [0.7, 1.0, 1.6][seed as usize % 3];
            let depth = 1 + seed as usize % 4;
            let mut field = LikelihoodField::of_map(&map, sigma, depth);
            // A frozen field (the local map a front end matches against) carries the same.
            if seed % 2 == 1 {
                field.freeze();
            }
            // Each side grows or not: the edges that stay clip the kernels as before.
            let mut margin = || rng.random_range(0..3usize) * rng.random_range(0..9usize);
            // Every sixth keeps its size: walls only come and go.
            let margins = match seed % 6 {
                0 => (0, 0, 0, 0),
                _ => (margin(), margin(), margin(), margin()),
            };
            let (grown, became) = grown_map(&map, margins, 12, &mut rng);
            let mut carried = field.carried_onto(&grown).expect("a growth");
            carried.update(&grown, &became);
            let fresh = LikelihoodField::of_map(&grown, sigma, depth);
            let (gw, gh) = (
                grown.geometry().width() as i32,
                grown.geometry().height() as i32,
            );
            let windows = (-16..gw + 16, -16..gh + 16);
            let case = format!("seed {seed}, margins {margins:?}");
            assert_same_bounds(&carried, &fresh, depth, windows, &case);
        }
    }

    #[test]
    fn a_field_is_carried_only_onto_its_map_or_a_growth_of_it() {
        let map = random_map(21, 30, 30);
        let field = LikelihoodField::of_map(&map, 1.0, 2);
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(3);
        let (grown, _) = grown_map(&map, (4, 0, 0, 2), 0, &mut rng);
        assert!(field.carried_onto(&grown).is_some());
        let geo = grown.geometry();
        let at = |x: f64, res: f64| {
            GridGeometry::new(res, pose(x, 0.0, 0.0), geo.width(), geo.height()).unwrap()
        };
        // Cells shifted by half a cell, another resolution, a grid that lost old cells.
        for other in [at(-0.225, 0.05), at(-0.2, 0.1), at(0.05, 0.05)] {
            assert!(field.carried_onto(&OccupancyGrid::new(other)).is_none());
        }
    }

    #[test]
    fn interpolation_gradient_matches_finite_differences() {
        let map = random_map(5, 30, 30);
        let field = LikelihoodField::of_map(&map, 2.0, 0);
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(1);
        for _ in 0..200 {
            let (u, v) = (rng.random_range(5.0..25.0), rng.random_range(5.0..25.0));
            let (_, du, dv) = field.interpolate(u, v);
            let h = 1e-5;
            let nu = (field.interpolate(u + h, v).0 - field.interpolate(u - h, v).0) / (2.0 * h);
            let nv = (field.interpolate(u, v + h).0 - field.interpolate(u, v - h).0) / (2.0 * h);
            // Away from the kinks at cell centres the derivative is exact.
            if ((u - 0.5).fract() - 0.5).abs() < 0.49 && ((v - 0.5).fract() - 0.5).abs() < 0.49 {
                assert!((du - nu).abs() < 1e-4 && (dv - nv).abs() < 1e-4);
            }
        }
    }
}
