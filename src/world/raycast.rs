//! The ray walker: distance from a point along a direction to the first wall cell of the world.
//!
//! Exact on the raster (it returns the distance at which the ray enters the first wall cell, as a
//! cell-by-cell walk would) but it skips empty space: every free cell stores how far one may jump
//! from anywhere inside it without reaching a wall, taken from the Euclidean distance transform
//! (the distance between the cell's square and the nearest wall square, rounded down to quarter
//! cells: a jump that long ends at the latest on a wall's edge, where the walk stops as it
//! enters).
//! Near walls, where the jump would be shorter than half a cell, it steps to the next cell
//! boundary as Amanatides & Woo ("A fast voxel traversal algorithm for ray tracing", 1987). This is
//! the empty-space skipping of distance-field ray marching (as in rangelibc's "ray marching")
//! made exact by the boundary steps.
//!
//! The codes live on the raster padded with a ring of exit cells that the distance transform
//! counts as walls: no jump can leave the padded raster, so a step needs no bounds test.
//!
//! [`RayCaster::cast_many`] advances several rays in lock-step, so that the processor overlaps the
//! memory latency of one ray's step with the others': a single ray's walk is a chain of dependent
//! loads, and that latency, not arithmetic, is what bounds it.
//!
//! Walks run in single precision, eight to a SIMD register. The ray walked is the one single
//! precision holds (origin in cell units and direction rounded to f32), by every walker, the
//! cell-by-cell reference included; positions along it carry a relative error of ~1e-7, so a
//! range is exact to ~1e-5 of a cell on a 300-cell beam (0.5 µm at 0.05 m), and a ray can only
//! disagree with the exact walk where it passes a wall's corner closer than that.

use super::World;
use crate::grid::distance::squared_distance_transform;

#[cfg(target_arch = "x86_64")]
mod avx2;

/// Cell code: a wall.
const WALL: u8 = 0;
/// Cell code: the ring of cells just outside the raster, where rays leave.
const EXIT: u8 = 1;
/// Cell code: free, but a wall is too near to jump; step to the next cell boundary.
const WALK: u8 = 2;
/// Jumps are stored in units of this many cells.
const JUMP_UNIT: f32 = 0.25;
/// Rays the portable walker interleaves.
const LANES: usize = 8;
/// The longest side, in cells, of a world's raster. The walks hold positions in single
/// precision, to 2⁻⁸ of a cell this far from the origin (and a cell index exactly, which stops
/// at 2²⁴).
pub const MAX_WORLD_SIDE: usize = 1 << 16;

/// Why a `width` × `height` raster is too long a world for the walks, if it is.
pub fn side_past_the_limit(width: usize, height: usize) -> Option<String> {
    (width.max(height) > MAX_WORLD_SIDE).then(|| {
        format!("{width} × {height} cells: a world's side may not pass {MAX_WORLD_SIDE} cells")
    })
}
/// Bytes after the last cell's code that a four-byte read from it may touch.
const GATHER_SLACK: usize = 3;
/// The smallest direction component a walk divides by.
const TINY: f32 = 1e-30;

/// A ray to cast: origin (m), unit direction, and the largest distance of interest (m).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct RayQuery {
    /// Origin x (m, world frame).
    pub x: f64,
    /// Origin y (m, world frame).
    pub y: f64,
    /// Unit direction x.
    pub dx: f64,
    /// Unit direction y.
    pub dy: f64,
    /// Largest distance of interest (m).
    pub max_range: f64,
}

/// A world prepared for fast ray casting.
#[derive(Debug, Clone)]
pub struct RayCaster {
    /// Raster size in cells (without the exit ring).
    width: i64,
    height: i64,
    /// Row length of `codes` (width + 2).
    stride: i64,
    resolution: f64,
    inv_resolution: f64,
    origin: (f64, f64),
    /// Per cell of the padded raster: `WALL`, `EXIT`, `WALK`, or `k > WALK` = free, and a jump of
    /// `(k − WALK)·JUMP_UNIT` cells is safe.
    codes: Vec<u8>,
    /// Jump length in cells per code (0 for `WALL` and `WALK`).
    jumps: [f32; 256],
}

/// The state of one ray being walked, in cell units. Single precision: eight walks fit a SIMD
/// register instead of four, and a position n cells from the origin is held to n·2⁻²⁴ of a cell
/// (a thousandth of a cell on a raster 16 000 cells long), far below any lidar's noise.
#[derive(Debug, Clone, Copy, Default)]
struct Walk {
    px: f32,
    py: f32,
    dx: f32,
    dy: f32,
    inv_dx: f32,
    inv_dy: f32,
    off_x: f32,
    off_y: f32,
    t: f32,
    t_max: f32,
    cx: i64,
    cy: i64,
    step_x: i64,
    step_y: i64,
}

/// Rays to walk, by index: a list of queries, or a fan from one point.
trait WalkSource {
    fn count(&self) -> usize;
    /// The walk of ray `i`, `None` when it never enters the raster within range.
    fn walk(&self, caster: &RayCaster, i: usize) -> Option<Walk>;
}

impl WalkSource for [RayQuery] {
    fn count(&self) -> usize {
        self.len()
    }

    #[inline]
    fn walk(&self, caster: &RayCaster, i: usize) -> Option<Walk> {
        caster.start(&self[i])
    }
}

/// The start shared by the rays of a fan: the origin in padded cell units, its cell, the range.
#[derive(Debug, Clone, Copy)]
struct FanOrigin {
    px: f64,
    py: f64,
    t_max: f64,
    cx: i64,
    cy: i64,
}

/// Rays from one point inside the raster.
struct Fan<'a> {
    origin: FanOrigin,
    directions: &'a [(f64, f64)],
}

impl WalkSource for Fan<'_> {
    fn count(&self) -> usize {
        self.directions.len()
    }

    #[inline]
    fn walk(&self, caster: &RayCaster, i: usize) -> Option<Walk> {
        let (dx, dy) = self.directions[i];
        caster.start_in_fan(&self.origin, dx, dy)
    }
}

impl Walk {
    /// A walk from (`px`, `py`) (padded cell units) along the unit direction (dx, dy), at
    /// parameter `t` of `t_max`, in cell `cell`.
    #[inline]
    fn along(px: f64, py: f64, dx: f64, dy: f64, (t, t_max): (f64, f64), cell: (i64, i64)) -> Self {
        let (dx, dy) = (dx as f32, dy as f32);
        Self {
            px: px as f32,
            py: py as f32,
            dx,
            dy,
            inv_dx: 1.0 / not_tiny(dx),
            inv_dy: 1.0 / not_tiny(dy),
            // The boundary crossed next is at cell index + offset (1 moving up, 0 moving down).
            off_x: f32::from(u8::from(dx >= 0.0)),
            off_y: f32::from(u8::from(dy >= 0.0)),
            t: t as f32,
            t_max: t_max as f32,
            cx: cell.0,
            cy: cell.1,
            step_x: if dx >= 0.0 { 1 } else { -1 },
            step_y: if dy >= 0.0 { 1 } else { -1 },
        }
    }
}

/// `d`, or ±[`TINY`] (the sign of `d`, +0 counting as positive) where `d` is smaller: a component
/// that small reaches its next boundary only at a parameter of ~10³⁰ cells, and its reciprocal
/// stays finite, so that no boundary parameter is 0 · ∞.
#[inline]
fn not_tiny(d: f32) -> f32 {
    if d.abs() >= TINY {
        d
    } else if d >= 0.0 {
        TINY
    } else {
        -TINY
    }
}

/// What one step of a walk found.
enum Step {
    Going,
    Hit(f64),
    Miss,
}

impl RayCaster {
    /// Prepares `world` (computes its distance transform).
    ///
    /// # Panics
    /// If a side of the world's raster passes [`MAX_WORLD_SIDE`] cells (worlds read from files
    /// are refused with an error before that).
    pub fn new(world: &World) -> Self {
        let g = world.geometry();
        let (w, h) = (g.width(), g.height());
        if let Some(why) = side_past_the_limit(w, h) {
            panic!("{why}");
        }
        let (pw, ph) = (w + 2, h + 2);
        let mut blocked = vec![true; pw * ph];
        for row in 0..h {
            for col in 0..w {
                blocked[(row + 1) * pw + col + 1] = world.is_wall(col, row);
            }
        }
        let sq = squared_distance_transform(pw, ph, &blocked);
        let mut codes: Vec<u8> = (0..pw * ph)
            .map(|i| {
                let (col, row) = (i % pw, i / pw);
                if col == 0 || row == 0 || col == pw - 1 || row == ph - 1 {
                    return EXIT;
                }
                if blocked[i] {
                    return WALL;
                }
                let unit = f64::from(JUMP_UNIT);
                let units = (square_clearance(&sq, pw, col, row) / unit).floor();
                if units * unit >= 0.5 {
                    units.min(f64::from(255 - WALK)) as u8 + WALK
                } else {
                    WALK
                }
            })
            .collect();
        // A SIMD gather reads four bytes from each cell's code on: past the last cell, three
        // more that belong to no cell.
        codes.extend([EXIT; GATHER_SLACK]);
        let mut jumps = [0.0; 256];
        for (k, j) in jumps.iter_mut().enumerate().skip(WALK as usize + 1) {
            *j = (k - WALK as usize) as f32 * JUMP_UNIT;
        }
        let o = g.origin().translation;
        Self {
            width: w as i64,
            height: h as i64,
            stride: pw as i64,
            resolution: g.resolution(),
            inv_resolution: 1.0 / g.resolution(),
            origin: (o.x, o.y),
            codes,
            jumps,
        }
    }

    /// Distance (m) from world point (x, y) along the unit direction (dx, dy) to the first wall,
    /// or `None` when there is none within `max_range` (m). A ray starting inside a wall returns 0.
    /// Outside the raster there are no walls.
    pub fn cast(&self, x: f64, y: f64, dx: f64, dy: f64, max_range: f64) -> Option<f64> {
        let mut walk = self.start(&RayQuery {
            x,
            y,
            dx,
            dy,
            max_range,
        })?;
        loop {
            match self.step(&mut walk) {
                Step::Going => {}
                Step::Hit(d) => return Some(d),
                Step::Miss => return None,
            }
        }
    }

    /// A lower bound (m) on the distance from world point (x, y) to the nearest wall: the jump
    /// its cell allows, 0 near a wall and outside the raster.
    pub fn clearance(&self, x: f64, y: f64) -> f64 {
        let px = (x - self.origin.0) * self.inv_resolution;
        let py = (y - self.origin.1) * self.inv_resolution;
        if !(px >= 0.0 && py >= 0.0 && px < self.width as f64 && py < self.height as f64) {
            return 0.0;
        }
        let cell = (py as i64 + 1) * self.stride + px as i64 + 1;
        f64::from(self.jumps[self.codes[cell as usize] as usize]) * self.resolution
    }

    /// Casts every ray of `rays` into `out` (same answers as [`RayCaster::cast`], bit for bit),
    /// several at a time: twenty-four in SIMD lanes where the processor has AVX2, else
    /// [`RayCaster::cast_many_scalar`].
    pub fn cast_many(&self, rays: &[RayQuery], out: &mut [Option<f64>]) {
        assert_eq!(rays.len(), out.len(), "one answer per ray");
        self.walk_all(rays, out);
    }

    /// Casts a fan of rays from one point, (`x`, `y`), along each unit direction (dx, dy) of
    /// `directions`, up to `max_range` (m), into `out`: the answers of [`RayCaster::cast_many`]
    /// on the same rays, bit for bit, with the work a ray's start shares with the others (the
    /// origin's cell, the range in cells) done once. A laser's scan.
    pub fn cast_fan(
        &self,
        x: f64,
        y: f64,
        directions: &[(f64, f64)],
        max_range: f64,
        out: &mut [Option<f64>],
    ) {
        assert_eq!(directions.len(), out.len(), "one answer per ray");
        match self.fan_origin(x, y, max_range) {
            Some(origin) => self.walk_all(&Fan { origin, directions }, out),
            None => self.walk_all(fan_queries(x, y, directions, max_range).as_slice(), out),
        }
    }

    fn walk_all<S: WalkSource + ?Sized>(&self, rays: &S, out: &mut [Option<f64>]) {
        #[cfg(target_arch = "x86_64")]
        if avx2::available() {
            // SAFETY: the processor has AVX2.
            unsafe { avx2::cast_many(self, rays, out) };
            return;
        }
        self.walk_all_scalar(rays, out);
    }

    /// [`RayCaster::cast_many`] without SIMD: eight walks interleaved in scalar code. What runs
    /// on processors without AVX2; public so that the benchmark can set one against the other.
    pub fn cast_many_scalar(&self, rays: &[RayQuery], out: &mut [Option<f64>]) {
        assert_eq!(rays.len(), out.len(), "one answer per ray");
        self.walk_all_scalar(rays, out);
    }

    fn walk_all_scalar<S: WalkSource + ?Sized>(&self, rays: &S, out: &mut [Option<f64>]) {
        let mut lanes = [Walk::default(); LANES];
        let mut owner = [usize::MAX; LANES];
        let mut next = 0;
        let mut active = 0;
        for k in 0..LANES {
            if let Some((w, i)) = self.next_walk(rays, out, &mut next) {
                (lanes[k], owner[k]) = (w, i);
                active += 1;
            }
        }
        while active > 0 {
            for k in 0..LANES {
                if owner[k] == usize::MAX {
                    continue;
                }
                out[owner[k]] = match self.step(&mut lanes[k]) {
                    Step::Going => continue,
                    Step::Hit(d) => Some(d),
                    Step::Miss => None,
                };
                match self.next_walk(rays, out, &mut next) {
                    Some((w, i)) => (lanes[k], owner[k]) = (w, i),
                    None => {
                        owner[k] = usize::MAX;
                        active -= 1;
                    }
                }
            }
        }
    }

    /// The next ray from `rays[*next..]` that enters the raster within range, with its index; rays
    /// that do not are answered in `out` on the way.
    #[inline]
    fn next_walk<S: WalkSource + ?Sized>(
        &self,
        rays: &S,
        out: &mut [Option<f64>],
        next: &mut usize,
    ) -> Option<(Walk, usize)> {
        while *next < rays.count() {
            let i = *next;
            *next += 1;
            match rays.walk(self, i) {
                Some(w) => return Some((w, i)),
                None => out[i] = None,
            }
        }
        None
    }

    /// What the rays of a fan from (`x`, `y`) share at their start, when that point lies inside
    /// the raster and the range is a number (else the rays start one by one, from outside).
    fn fan_origin(&self, x: f64, y: f64, max_range: f64) -> Option<FanOrigin> {
        let (px, py) = self.padded(x, y);
        let t_max = self.range_in_cells(max_range);
        let inside =
            px >= 1.0 && py >= 1.0 && px < (self.width + 1) as f64 && py < (self.height + 1) as f64;
        (inside && t_max >= 0.0).then(|| FanOrigin {
            px,
            py,
            t_max,
            cx: (px as i64).clamp(1, self.width),
            cy: (py as i64).clamp(1, self.height),
        })
    }

    /// World point (x, y) in padded cell units (the raster's cell (0, 0) is padded cell (1, 1)),
    /// rounded to single precision as walks hold it: the ray's origin for every walker, the
    /// cell-by-cell reference included, so that a position and its cell never disagree.
    #[inline]
    fn padded(&self, x: f64, y: f64) -> (f64, f64) {
        let px = (x - self.origin.0) * self.inv_resolution + 1.0;
        let py = (y - self.origin.1) * self.inv_resolution + 1.0;
        (f64::from(px as f32), f64::from(py as f32))
    }

    /// A range (m) in cells, rounded as walks hold it.
    #[inline]
    fn range_in_cells(&self, max_range: f64) -> f64 {
        f64::from((max_range * self.inv_resolution) as f32)
    }

    /// The walk of a ray from a fan's origin, inside the raster, along the unit direction
    /// (dx, dy): it starts at t = 0 in the origin's cell, and takes that cell's jump here (the
    /// same jump for every ray of a fan, and a tenth of a scan's steps); `None` when the ray
    /// sees nothing.
    #[inline]
    fn start_in_fan(&self, o: &FanOrigin, dx: f64, dy: f64) -> Option<Walk> {
        if !(dx.is_finite() && dy.is_finite()) {
            return None;
        }
        let mut walk = Walk::along(o.px, o.py, dx, dy, (0.0, o.t_max), (o.cx, o.cy));
        if self.codes[(o.cy * self.stride + o.cx) as usize] > WALK {
            match self.step(&mut walk) {
                Step::Going => {}
                Step::Miss | Step::Hit(_) => return None,
            }
        }
        Some(walk)
    }

    /// The walk of a ray, placed at its entry into the raster; `None` if it never enters it within range.
    #[inline]
    fn start(&self, q: &RayQuery) -> Option<Walk> {
        // A ray from inside the raster starts as a fan's rays do; the rest enter from outside.
        if let Some(origin) = self.fan_origin(q.x, q.y, q.max_range) {
            return self.start_in_fan(&origin, q.dx, q.dy);
        }
        let (dx, dy) = rounded_direction(q.dx, q.dy);
        let (px, py) = self.padded(q.x, q.y);
        if !(dx.is_finite() && dy.is_finite() && px.is_finite() && py.is_finite()) {
            return None;
        }
        let t_max = self.range_in_cells(q.max_range);
        let (w, h) = (self.width as f64, self.height as f64);
        let t = entry_distance(px - 1.0, py - 1.0, dx, dy, w, h)?;
        // t_max may be NaN (a NaN range): such a ray sees nothing.
        if t > t_max || t_max.is_nan() {
            return None;
        }
        let cell = (
            ((px + t * dx) as i64).clamp(1, self.width),
            ((py + t * dy) as i64).clamp(1, self.height),
        );
        Some(Walk::along(px, py, dx, dy, (t, t_max), cell))
    }

    /// One step: a jump where the cell allows it, else a step to the next cell boundary.
    #[inline(always)]
    fn step(&self, w: &mut Walk) -> Step {
        let code = self.codes[(w.cy * self.stride + w.cx) as usize];
        if code < WALK {
            return if code == WALL {
                Step::Hit(f64::from(w.t) * self.resolution)
            } else {
                Step::Miss
            };
        }
        if code > WALK {
            let t = w.t + self.jumps[code as usize];
            if t > w.t_max {
                return Step::Miss;
            }
            w.t = t;
            let (x, y) = (w.px + t * w.dx, w.py + t * w.dy);
            debug_assert!(
                x >= 0.0 && y >= 0.0 && x < self.stride as f32 && y < (self.height + 2) as f32
            );
            // SAFETY: a jump never passes into a wall or the exit ring (the distance transform counts the
            // ring as walls), so x and y are finite and inside the padded raster, whose size fits i64.
            // The hottest line of the simulator: the checked casts cost ~10 % of the walker's
            // instructions (callgrind, classroom-three).
            unsafe {
                w.cx = x.to_int_unchecked::<i64>();
                w.cy = y.to_int_unchecked::<i64>();
            }
        } else {
            // To the next boundary, and into the neighbour across it (explicitly: a position
            // nudged past the boundary could round back when the ray runs almost along it).
            let tx = (w.cx as f32 + w.off_x - w.px) * w.inv_dx;
            let ty = (w.cy as f32 + w.off_y - w.py) * w.inv_dy;
            let x_first = tx < ty;
            let t = if x_first { tx } else { ty };
            if t > w.t_max {
                return Step::Miss;
            }
            w.t = w.t.max(t);
            w.cx += if x_first { w.step_x } else { 0 };
            w.cy += if x_first { 0 } else { w.step_y };
        }
        Step::Going
    }

    /// The same answer as [`RayCaster::cast`], by walking every cell (Amanatides & Woo). The
    /// reference that the fast walker is tested and benchmarked against.
    pub fn cast_cell_by_cell(
        &self,
        x: f64,
        y: f64,
        dx: f64,
        dy: f64,
        max_range: f64,
    ) -> Option<f64> {
        let (px, py) = self.padded(x, y);
        let (px, py) = (px - 1.0, py - 1.0);
        let (dx, dy) = rounded_direction(dx, dy);
        let t_max = self.range_in_cells(max_range);
        let mut t = entry_distance(px, py, dx, dy, self.width as f64, self.height as f64)?;
        let (step_x, step_y) = (if dx > 0.0 { 1 } else { -1 }, if dy > 0.0 { 1 } else { -1 });
        let mut cx = ((px + t * dx).floor() as i64).clamp(0, self.width - 1);
        let mut cy = ((py + t * dy).floor() as i64).clamp(0, self.height - 1);
        let t_delta_x = if dx != 0.0 {
            (1.0 / dx).abs()
        } else {
            f64::INFINITY
        };
        let t_delta_y = if dy != 0.0 {
            (1.0 / dy).abs()
        } else {
            f64::INFINITY
        };
        let mut t_next_x = if dx != 0.0 {
            ((cx + i64::from(dx > 0.0)) as f64 - px) / dx
        } else {
            f64::INFINITY
        };
        let mut t_next_y = if dy != 0.0 {
            ((cy + i64::from(dy > 0.0)) as f64 - py) / dy
        } else {
            f64::INFINITY
        };
        loop {
            if t > t_max {
                return None;
            }
            if self.codes[((cy + 1) * self.stride + cx + 1) as usize] == WALL {
                return Some(t * self.resolution);
            }
            if t_next_x < t_next_y {
                t = t_next_x;
                t_next_x += t_delta_x;
                cx += step_x;
            } else {
                t = t_next_y;
                t_next_y += t_delta_y;
                cy += step_y;
            }
            if cx < 0 || cy < 0 || cx >= self.width || cy >= self.height {
                return None;
            }
        }
    }
}

/// A direction rounded to single precision, as walks hold it.
#[inline]
fn rounded_direction(dx: f64, dy: f64) -> (f64, f64) {
    (f64::from(dx as f32), f64::from(dy as f32))
}

/// The rays of a fan from (`x`, `y`) along `directions`, one query each.
fn fan_queries(x: f64, y: f64, directions: &[(f64, f64)], max_range: f64) -> Vec<RayQuery> {
    directions
        .iter()
        .map(|&(dx, dy)| RayQuery {
            x,
            y,
            dx,
            dy,
            max_range,
        })
        .collect()
}

/// The distance (cells) between the square of the interior cell (`col`, `row`) and the nearest
/// wall square, from the squared distance transform `sq` between cell centres. Two unit squares
/// whose centres are (a, b) apart are `√(max(|a|−1, 0)² + max(|b|−1, 0)²)` apart, which is the
/// distance between the centres once either is moved by at most one cell along each axis: the
/// smallest centre distance over the 3 × 3 neighbourhood. Longer than the centre distance less
/// √2 everywhere but on diagonals: walks on the cave take 13 % fewer steps.
fn square_clearance(sq: &[f32], stride: usize, col: usize, row: usize) -> f64 {
    let mut nearest = f32::INFINITY;
    for r in row - 1..=row + 1 {
        for c in col - 1..=col + 1 {
            nearest = nearest.min(sq[r * stride + c]);
        }
    }
    f64::from(nearest).sqrt()
}

/// Parameter (in cells) at which the ray enters the box [0, w] × [0, h]; 0 when it starts inside.
#[inline]
fn entry_distance(px: f64, py: f64, dx: f64, dy: f64, w: f64, h: f64) -> Option<f64> {
    if px >= 0.0 && py >= 0.0 && px < w && py < h {
        return Some(0.0);
    }
    let (mut t0, mut t1) = (0.0f64, f64::INFINITY);
    for (p, d, size) in [(px, dx, w), (py, dy, h)] {
        if d == 0.0 {
            if p < 0.0 || p >= size {
                return None;
            }
        } else {
            let (a, b) = ((0.0 - p) / d, (size - p) / d);
            t0 = t0.max(a.min(b));
            t1 = t1.min(a.max(b));
        }
    }
    (t0 < t1).then_some(t0)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::grid::GridGeometry;
    use crate::pose::pose;
    use rand::{RngExt, SeedableRng};

    /// The same hit, to single precision's rounding (a walk of up to 300 cells at 0.05 m holds
    /// positions to ~1e-5 of a cell), or the same miss.
    fn assert_same(a: Option<f64>, b: Option<f64>) {
        match (a, b) {
            (Some(x), Some(y)) => assert!((x - y).abs() < 1e-5, "{x} vs {y}"),
            (None, None) => {}
            other => panic!("{other:?}"),
        }
    }

    fn random_world(seed: u64, n: usize) -> World {
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(seed);
        let g = GridGeometry::new(0.05, pose(-1.0, 2.0, 0.0), n, n).unwrap();
        let mut walls = vec![false; n * n];
        for _ in 0..30 {
            let (x, y) = (rng.random_range(0..n), rng.random_range(0..n));
            let (w, h) = (rng.random_range(1..12), rng.random_range(1..12));
            for r in y..(y + h).min(n) {
                for c in x..(x + w).min(n) {
                    walls[r * n + c] = true;
                }
            }
        }
        World::from_walls(g, walls)
    }

    #[test]
    fn beam_to_a_known_wall_returns_the_geometric_distance() {
        // A wall column at x ∈ [2.0, 2.05): a ray from (0.525, 1.0) towards +x hits it at 1.475 m.
        let n = 60;
        let g = GridGeometry::new(0.05, pose(0.0, 0.0, 0.0), n, n).unwrap();
        let walls = (0..n * n).map(|i| i % n == 40).collect();
        let caster = RayCaster::new(&World::from_walls(g, walls));
        let d = caster.cast(0.525, 1.0, 1.0, 0.0, 10.0).unwrap();
        assert!((d - 1.475).abs() < 1e-9, "{d}");
        // At 60°, the geometric distance is 1.475 / cos 60°.
        let a = 60f64.to_radians();
        let d = caster.cast(0.525, 0.2, a.cos(), a.sin(), 10.0).unwrap();
        assert!((d - 1.475 / a.cos()).abs() < 0.05, "{d}");
        assert_eq!(caster.cast(0.525, 1.0, 1.0, 0.0, 1.4), None);
        assert_eq!(caster.cast(0.525, 1.0, -1.0, 0.0, 10.0), None);
    }

    #[test]
    fn skipping_walker_agrees_with_cell_by_cell_walk() {
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(99);
        for seed in 0..8 {
            let world = random_world(seed, 120);
            let caster = RayCaster::new(&world);
            for _ in 0..5000 {
                // Origins also outside the raster, to exercise the entry clip.
                let x = rng.random_range(-2.0..6.0);
                let y = rng.random_range(1.0..9.0);
                let a: f64 = rng.random_range(-3.2..3.2);
                let range = rng.random_range(0.1..12.0);
                let fast = caster.cast(x, y, a.cos(), a.sin(), range);
                let slow = caster.cast_cell_by_cell(x, y, a.cos(), a.sin(), range);
                assert_same(fast, slow);
            }
        }
    }

    #[test]
    fn batched_casts_equal_single_casts() {
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(5);
        let world = random_world(11, 150);
        let caster = RayCaster::new(&world);
        for n in [0, 1, 3, 8, 9, 100, 1000] {
            let rays: Vec<RayQuery> = (0..n)
                .map(|_| {
                    let a: f64 = rng.random_range(-3.2..3.2);
                    RayQuery {
                        x: rng.random_range(-3.0..8.0),
                        y: rng.random_range(0.0..11.0),
                        dx: a.cos(),
                        dy: a.sin(),
                        max_range: rng.random_range(0.0..10.0),
                    }
                })
                .collect();
            let mut out = vec![Some(-1.0); n];
            caster.cast_many(&rays, &mut out);
            let mut scalar = vec![Some(-1.0); n];
            caster.cast_many_scalar(&rays, &mut scalar);
            for ((q, got), by_scalar) in rays.iter().zip(&out).zip(&scalar) {
                assert_eq!(*got, caster.cast(q.x, q.y, q.dx, q.dy, q.max_range));
                assert_eq!(got, by_scalar);
            }
        }
    }

    /// Scans as the lidar casts them (many beams from one origin, neighbours alike), where the
    /// SIMD walker's lanes finish nearly together, as a batch and as a fan: bit for bit the
    /// single casts. Origins inside and outside the raster, ranges including none and nonsense,
    /// a first beam along an axis or NaN.
    #[test]
    fn scans_cast_in_batches_and_fans_equal_single_casts() {
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(8);
        for seed in 0..6 {
            let caster = RayCaster::new(&random_world(seed, 160));
            for case in 0..60 {
                let (x, y) = (rng.random_range(-3.0..9.0), rng.random_range(0.0..12.0));
                let max_range = [8.0, 8.0, 0.0, -1.0, f64::NAN, 30.0][case % 6];
                let heading: f64 = rng.random_range(-3.2..3.2);
                let beams = [1, 5, 180, 361][rng.random_range(0..4)];
                let mut directions: Vec<(f64, f64)> = (0..beams)
                    .map(|b| {
                        let a = heading + b as f64 * std::f64::consts::TAU / beams as f64;
                        (a.cos(), a.sin())
                    })
                    .collect();
                directions[0] = [directions[0], (1.0, 0.0), (0.0, -1.0), (f64::NAN, 0.0)][case % 4];
                let rays = fan_queries(x, y, &directions, max_range);
                let mut batch = vec![Some(-1.0); beams];
                caster.cast_many(&rays, &mut batch);
                let mut fan = vec![Some(-1.0); beams];
                caster.cast_fan(x, y, &directions, max_range, &mut fan);
                // The portable walker on the fan, as processors without AVX2 cast it.
                let mut portable = batch.clone();
                if let Some(origin) = caster.fan_origin(x, y, max_range) {
                    portable.fill(Some(-1.0));
                    let fan = Fan {
                        origin,
                        directions: &directions,
                    };
                    caster.walk_all_scalar(&fan, &mut portable);
                }
                for (i, q) in rays.iter().enumerate() {
                    let one = caster
                        .cast(q.x, q.y, q.dx, q.dy, q.max_range)
                        .map(f64::to_bits);
                    for (way, got) in [
                        ("batch", batch[i]),
                        ("fan", fan[i]),
                        ("portable fan", portable[i]),
                    ] {
                        assert_eq!(
                            got.map(f64::to_bits),
                            one,
                            "seed {seed}, case {case}, {way}"
                        );
                    }
                }
            }
        }
    }

    #[test]
    fn clearance_beside_a_straight_wall_is_the_whole_gap() {
        // A 40-cell walled square at 0.1 m: the cell k cells in from the left wall's inner face
        // (column k + 1) is k cells from the wall's square, and a jump that long is safe; the
        // bound from centre distances alone would give k − 0.41.
        let world = World::walled_square(40, 0.1);
        let caster = RayCaster::new(&world);
        assert_eq!(
            caster.clearance(0.15, 2.05),
            0.0,
            "a cell touching the wall walks"
        );
        for k in 1..8usize {
            let x = (k as f64 + 1.5) * 0.1;
            let expected = k as f64 * 0.1;
            let got = caster.clearance(x, 2.05);
            assert!((got - expected).abs() < 1e-12, "column {}: {got} m", k + 1);
        }
    }

    #[test]
    fn clearance_never_exceeds_the_distance_to_the_nearest_wall() {
        let world = random_world(6, 100);
        let caster = RayCaster::new(&world);
        let g = world.geometry();
        let walls: Vec<(f64, f64)> = (0..100 * 100)
            .filter(|&i| world.is_wall(i % 100, i / 100))
            .map(|i| {
                let c = g.from_cell_coords((i % 100) as f64 + 0.5, (i / 100) as f64 + 0.5);
                (c.x, c.y)
            })
            .collect();
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(12);
        let mut open = 0;
        for _ in 0..3000 {
            let (x, y) = (rng.random_range(-1.5..4.5), rng.random_range(1.5..7.5));
            let clearance = caster.clearance(x, y);
            // Distance to the nearest wall square: its centre's distance less at most a half
            // diagonal.
            let nearest = walls
                .iter()
                .map(|&(wx, wy)| {
                    let (ex, ey) = (
                        ((x - wx).abs() - 0.025).max(0.0),
                        ((y - wy).abs() - 0.025).max(0.0),
                    );
                    ex.hypot(ey)
                })
                .fold(f64::INFINITY, f64::min);
            assert!(
                clearance <= nearest + 1e-12,
                "({x}, {y}): {clearance} > {nearest}"
            );
            if clearance > 0.1 {
                open += 1;
            }
        }
        assert!(open > 300, "only {open} points with clearance above 0.1 m");
    }

    /// Regression: a ray starting on a cell boundary and running almost along it (direction
    /// component ~1e-16) once looped for ever, its nudged position rounding back into the same cell.
    #[test]
    fn rays_starting_on_a_boundary_and_running_along_it_terminate() {
        let world = random_world(4, 100);
        let caster = RayCaster::new(&world);
        for k in 0..100 {
            let (x, y) = (-1.0 + 0.05 * k as f64, 2.0 + 0.05 * (k % 50) as f64);
            for (dx, dy) in [
                (-1.8e-16, 1.0),
                (1.8e-16, -1.0),
                (1.0, -1e-17),
                (-1.0, 3e-17),
                (-0.0, -1.0),
            ] {
                assert_same(
                    caster.cast(x, y, dx, dy, 9.0),
                    caster.cast_cell_by_cell(x, y, dx, dy, 9.0),
                );
            }
        }
    }

    #[test]
    fn axis_aligned_rays_work() {
        let world = random_world(3, 80);
        let caster = RayCaster::new(&world);
        for (dx, dy) in [(1.0, 0.0), (-1.0, 0.0), (0.0, 1.0), (0.0, -1.0)] {
            for k in 0..50 {
                let (x, y) = (-0.9 + 0.077 * k as f64, 2.1 + 0.071 * k as f64);
                assert_same(
                    caster.cast(x, y, dx, dy, 9.0),
                    caster.cast_cell_by_cell(x, y, dx, dy, 9.0),
                );
            }
        }
    }
}
