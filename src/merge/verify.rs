//! The evidence for a candidate transform, read off the two maps at the coarser one's cell size.
//!
//! Birk & Carpin's acceptance index counts every cell where the maps disagree, so a wall one cell
//! off — what any resampling or a one-cell SLAM error produces — costs as much as a wall where the
//! other map saw through. Here walls are compared with a tolerance of one cell (eight neighbours)
//! or 5 cm, whichever is larger, in both directions: a wall of B that lands where A saw free space
//! far from any of A's walls, or a wall of A inside B's free space far from B's walls, contradicts
//! the transform. A true transform leaves almost no contradiction in either direction; an alias of
//! a symmetric or repetitive map matches many walls too, but puts some of the other map's walls in
//! the open. Matched walls that all run one way (a corridor, one long wall) hold the transform
//! across them but not along them, so the evidence also says how much matched wall faces the
//! least constrained direction (the degeneracy test of point-to-line registration). Everything
//! is counted in cells of one size and reported in metres, so that the thresholds hold across
//! resolutions.
//!
//! Two SLAM runs of one building never agree cell for cell: each bends its map a little (a wall
//! lands 10–20 cm from the other map's copy, in its free space), doubles a wall it saw twice, or
//! maps a person walking by. On the real-map benchmark such "contradictions" came to 10–40 m
//! against 60–330 m of shared wall at right transforms, and sank the net score. So the walls are
//! also counted with a [`DriftTolerance`]: tile by tile under each tile's own small shift (a bend
//! is a shift locally), a wall beside its own map's matched wall being that wall's copy, small
//! blobs contradicting nothing. The aligner reads these figures only when no hypothesis passes
//! the rigid count, and asks more of them (see `align`). What is left often sits in a few tiles
//! that share almost no wall (a door shut in one run, shelving one robot saw: 4 m of such wall
//! outweighs 40 m of shared wall): the tolerant count also says which share of the compared wall
//! lies in disputed tiles, those whose contradictions outweigh their matches, and what the other
//! tiles score, so that the aligner can judge a transform on the tiles that do not dispute it.

use super::acceptance::{Agreement, CellMap};
use crate::grid::distance::within_squared_distance;
use crate::grid::{CellState, OccupancyGrid};
use crate::pose::Pose2;

/// How many metres of matched wall a metre of contradicting wall cancels: an alias of a symmetric
/// map matches most walls too, but not all. (The harness, seeds 1–6, 1344 cases: 10 against 5
/// gave 17 more successes and 3 fewer wrong merges.)
pub const CONTRADICTION_WEIGHT: f64 = 10.0;

/// Squared distance (cells) within which a wall matches a wall, at least: the eight neighbours.
const WALL_TOLERANCE_SQ: f32 = 2.0;
/// Distance (m) within which a wall matches a wall, at least: a SLAM map at 2 cm cells carries
/// wall jitter of a few centimetres, which one cell does not absorb.
const WALL_TOLERANCE_M: f64 = 0.05;

/// What one transform does to the two maps.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Evidence {
    /// Birk & Carpin's counts over the cells known in both.
    pub agreement: Agreement,
    /// Wall cells of B within a cell of a wall of A.
    pub b_walls_matched: usize,
    /// Wall cells of A (under B's cells) within a cell of a wall of B.
    pub a_walls_matched: usize,
    /// Wall cells of B on A's free space, no wall of A within a cell.
    pub b_walls_in_free: usize,
    /// Wall cells of A under B's free space, no wall of B within a cell.
    pub a_walls_in_free: usize,
    /// Cell size the counts are in (m).
    pub resolution: f64,
    /// Of the matched wall cells (both directions), those in disputed tiles: tiles of the drift
    /// tolerance where the contradictions outweigh the matches (0 in rigid evidence).
    pub disputed_matched: usize,
    /// Of the contradicting wall cells (both directions), those in disputed tiles.
    pub disputed_in_free: usize,
    /// Of the cells that disagree, those where one map's wall lies on the other's free space
    /// beside the other's own wall (within the walls' match tolerance): one wall drawn a cell
    /// apart, or thicker, by the two runs (0 in rigid evidence).
    pub beside_walls: usize,
}

impl Evidence {
    /// Metres of wall the maps share (the mean of both directions).
    pub fn matched_wall_m(&self) -> f64 {
        (self.b_walls_matched + self.a_walls_matched) as f64 / 2.0 * self.resolution
    }

    /// Metres of wall, of either map, standing in the other's free space.
    pub fn contradicting_wall_m(&self) -> f64 {
        (self.b_walls_in_free + self.a_walls_in_free) as f64 * self.resolution
    }

    /// Metres of shared wall less [`CONTRADICTION_WEIGHT`] times the metres of contradicting
    /// wall (negative when contradictions dominate).
    pub fn net_wall_m(&self) -> f64 {
        self.matched_wall_m() - CONTRADICTION_WEIGHT * self.contradicting_wall_m()
    }

    /// Share of the walls seen by both maps' known space that the other map confirms.
    pub fn wall_match(&self) -> f64 {
        let matched = (self.b_walls_matched + self.a_walls_matched) as f64;
        let all = matched + (self.b_walls_in_free + self.a_walls_in_free) as f64;
        if all == 0.0 { 0.0 } else { matched / all }
    }

    /// The evidence outside the disputed tiles: what the maps say where they do not contradict
    /// each other wholesale. The cell agreement is the whole overlap's. The disputed counts are
    /// kept for both directions together, so each kind's remainder is held by B's count (every
    /// figure reads the two directions' sum).
    pub fn undisputed(&self) -> Evidence {
        Evidence {
            b_walls_matched: (self.b_walls_matched + self.a_walls_matched)
                .saturating_sub(self.disputed_matched),
            a_walls_matched: 0,
            b_walls_in_free: (self.b_walls_in_free + self.a_walls_in_free)
                .saturating_sub(self.disputed_in_free),
            a_walls_in_free: 0,
            disputed_matched: 0,
            disputed_in_free: 0,
            ..*self
        }
    }

    /// Share of the compared wall (matched, both directions, and contradicting) that lies in
    /// disputed tiles.
    pub fn disputed_share(&self) -> f64 {
        let all = self.b_walls_matched
            + self.a_walls_matched
            + self.b_walls_in_free
            + self.a_walls_in_free;
        if all == 0 {
            0.0
        } else {
            (self.disputed_matched + self.disputed_in_free) as f64 / all as f64
        }
    }

    /// The acceptance index with the cells of [`Self::beside_walls`] counted as agreeing.
    pub fn acceptance_beside_walls(&self) -> f64 {
        Agreement {
            agree: self.agreement.agree + self.beside_walls,
            disagree: self.agreement.disagree - self.beside_walls,
        }
        .acceptance()
    }

    /// Area known in both (m²).
    pub fn overlap_m2(&self) -> f64 {
        self.agreement.overlap() as f64 * self.resolution * self.resolution
    }
}

/// A known cell of B: where it is, what it holds, whether a wall of B is within a cell.
#[derive(Debug, Clone, Copy)]
struct KnownCell {
    col: f64,
    row: f64,
    state: CellState,
    /// The state and whether a wall is near, as one [`evidence_code`] half.
    code: u8,
}

/// What decides a compared cell's part in [`Evidence`], in six bits: B's state and whether a wall
/// of B is near it (the low three), A's likewise (the high three). [`Verifier::evidence`] counts
/// cells per code, one look-up and no branch each, and reads the evidence off the counts.
fn evidence_code(state: CellState, near_wall: bool) -> u8 {
    state as u8 | u8::from(near_wall) << 2
}

/// The state and the near-wall flag back from an [`evidence_code`] half.
fn decode_evidence(half: u8) -> (CellState, bool) {
    let state = match half & 3 {
        0 => CellState::Unknown,
        1 => CellState::Free,
        _ => CellState::Occupied,
    };
    (state, half & 4 != 0)
}

/// A wall cell of B and how it constrains a transform: n nᵀ, with n the normal of the wall
/// through it (across the major axis of the second moment of the wall cells around it). A lone
/// cell constrains every direction by half; the trace is always one.
#[derive(Debug, Clone, Copy)]
struct WallCell {
    col: f64,
    row: f64,
    normal_moment: [f64; 3],
}

/// How much disagreement between two maps of one place is the SLAM runs' own doing, not the
/// transform's (see [`Verifier::drift_tolerant_evidence`]). Lengths in metres, so that they hold
/// across resolutions.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct DriftTolerance {
    /// Side of the tiles that each take their own small shift (m). Default 4.
    pub tile_m: f64,
    /// How far a tile may shift (m; at most 3 cells). Default 0.15; 0 compares walls rigidly.
    pub shift_m: f64,
    /// What a tile's shift costs, in metres of matched wall: a shift is taken only when it gains
    /// more. Default 0.5.
    pub shift_cost_m: f64,
    /// A wall within this of its own map's matched wall is that wall seen twice (m). Default 0.3;
    /// 0 counts every copy.
    pub doubled_m: f64,
    /// Wall blobs (cells linked within two cells) spanning less than this contradict nothing (m):
    /// a person walking by. Default 0.6; 0 counts every blob.
    pub lone_blob_m: f64,
}

impl Default for DriftTolerance {
    fn default() -> Self {
        Self {
            tile_m: DRIFT_TILE_M,
            shift_m: DRIFT_SHIFT_M,
            shift_cost_m: 0.5,
            doubled_m: 0.3,
            lone_blob_m: 0.6,
        }
    }
}

impl DriftTolerance {
    /// No tolerance: walls compared rigidly, every copy and blob counted.
    pub const RIGID: Self = Self {
        tile_m: DRIFT_TILE_M,
        shift_m: 0.0,
        shift_cost_m: 0.0,
        doubled_m: 0.0,
        lone_blob_m: 0.0,
    };
}

/// What a wall cell meets in the other map.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum Meets {
    /// A wall within the match tolerance.
    Wall,
    /// Free space, no wall within the tolerance.
    Free,
    /// Nothing known.
    Unknown,
}

fn meets(state: CellState, near_wall: bool) -> Meets {
    match state {
        CellState::Unknown => Meets::Unknown,
        CellState::Free if !near_wall => Meets::Free,
        _ => Meets::Wall,
    }
}

/// Side of the tiles whose walls [`Verifier::drift_tolerant_evidence`] compares under one shift (m).
pub const DRIFT_TILE_M: f64 = 4.0;
/// How far a tile may shift (m), and at most how many cells.
pub const DRIFT_SHIFT_M: f64 = 0.15;
const MAX_SHIFT_CELLS: i32 = 3;

/// The wall cells of `map` in blobs (wall cells linked within two cells) whose bounding box spans
/// less than the lone-blob size: a person walking by, a chair's legs, a speck of noise.
fn lone_walls(map: &OccupancyGrid, size_m: f64) -> Vec<bool> {
    let g = map.geometry();
    let (w, h) = (g.width() as i64, g.height() as i64);
    let span = size_m / g.resolution();
    let states = map.states();
    let mut lone = vec![false; states.len()];
    if span <= 0.0 {
        return lone;
    }
    let wall = |i: usize| states[i] == CellState::Occupied;
    let mut seen = vec![false; states.len()];
    let (mut stack, mut blob) = (Vec::new(), Vec::new());
    for start in 0..states.len() {
        if seen[start] || !wall(start) {
            continue;
        }
        seen[start] = true;
        stack.push(start);
        blob.clear();
        let (mut c0, mut r0, mut c1, mut r1) = (i64::MAX, i64::MAX, i64::MIN, i64::MIN);
        while let Some(i) = stack.pop() {
            blob.push(i);
            let (c, r) = ((i as i64) % w, (i as i64) / w);
            (c0, r0, c1, r1) = (c0.min(c), r0.min(r), c1.max(c), r1.max(r));
            for dy in -2..=2 {
                for dx in -2..=2 {
                    let (x, y) = (c + dx, r + dy);
                    if x >= 0 && y >= 0 && x < w && y < h {
                        let j = (y * w + x) as usize;
                        if !seen[j] && wall(j) {
                            seen[j] = true;
                            stack.push(j);
                        }
                    }
                }
            }
        }
        if (((c1 - c0).max(r1 - r0) + 1) as f64) < span {
            for &i in &blob {
                lone[i] = true;
            }
        }
    }
    lone
}

/// Half-width (cells) of the window a wall cell's direction is estimated over.
const DIRECTION_RADIUS: i32 = 3;

/// What the drift-tolerant count reads of the two maps besides their cells.
struct DriftCells {
    /// Wall cells (col, row) of each map.
    a_walls: Vec<(i32, i32)>,
    b_walls: Vec<(i32, i32)>,
    /// Wall cells of small isolated blobs (a person walking by): they contradict nothing.
    lone_a: Vec<bool>,
    lone_b: Vec<bool>,
}

/// The occupied cells (col, row) of `map`.
fn occupied_cells(map: &OccupancyGrid) -> Vec<(i32, i32)> {
    let g = map.geometry();
    (0..g.len())
        .filter(|&i| map.state(i) == CellState::Occupied)
        .map(|i| {
            let (c, r) = g.col_row(i);
            (c as i32, r as i32)
        })
        .collect()
}

/// The two maps on grids of one cell size, each with its walls' neighbourhoods.
pub struct Verifier<'a> {
    a: &'a OccupancyGrid,
    b: &'a OccupancyGrid,
    a_states: Vec<CellState>,
    near_a_wall: Vec<bool>,
    /// Each cell of A's [`evidence_code`], shifted to the high half.
    a_codes: Vec<u8>,
    b_states: Vec<CellState>,
    near_b_wall: Vec<bool>,
    /// The shifts (A's cells) a tile may take, nearest first, and the tiles' side (cells).
    shifts: Vec<(i32, i32)>,
    tile_cells: i32,
    /// How near (cells) a wall of its own map's must be matched for a wall to be its copy.
    doubled_cells: i32,
    /// What a tile's shift costs (cells of matched wall).
    shift_cost_cells: f64,
    drift: DriftTolerance,
    /// Built on the first drift-tolerant count: most verifiers never make one.
    drift_cells: std::sync::OnceLock<DriftCells>,
    b_known: Vec<KnownCell>,
    /// Built on the first [`Self::constraint_m`]: a search's verifier never asks.
    b_walls: std::sync::OnceLock<Vec<WallCell>>,
}

impl<'a> Verifier<'a> {
    /// `a` and `b` at the same cell size, each in its own frame, with the default drift tolerance.
    pub fn new(a: &'a OccupancyGrid, b: &'a OccupancyGrid) -> Self {
        Self::with_tolerance(a, b, DriftTolerance::default())
    }

    /// `a` and `b` at the same cell size, each in its own frame.
    pub fn with_tolerance(
        a: &'a OccupancyGrid,
        b: &'a OccupancyGrid,
        drift: DriftTolerance,
    ) -> Self {
        debug_assert!(
            (a.geometry().resolution() - b.geometry().resolution()).abs() < 1e-12,
            "verification compares cells of one size"
        );
        let gb = b.geometry();
        let (a_states, near_a_wall) = (a.states(), near_walls(a));
        let near_b_wall = near_walls(b);
        let b_states = b.states();
        // Only B's known cells are ever compared; most of a saved map is not.
        let b_known = b_states
            .iter()
            .copied()
            .enumerate()
            .filter(|(_, s)| *s != CellState::Unknown)
            .map(|(i, state)| {
                let (col, row) = gb.col_row(i);
                KnownCell {
                    col: col as f64,
                    row: row as f64,
                    state,
                    code: evidence_code(state, near_b_wall[i]),
                }
            })
            .collect();
        let res = a.geometry().resolution();
        let reach = ((drift.shift_m / res).ceil() as i32).clamp(0, MAX_SHIFT_CELLS);
        let mut shifts: Vec<(i32, i32)> = (-reach..=reach)
            .flat_map(|dy| (-reach..=reach).map(move |dx| (dx, dy)))
            .filter(|(dx, dy)| dx * dx + dy * dy <= reach * reach)
            .collect();
        shifts.sort_by_key(|(dx, dy)| (dx * dx + dy * dy, *dy, *dx));
        Self {
            a,
            b,
            a_codes: a_states
                .iter()
                .zip(&near_a_wall)
                .map(|(&state, &near)| evidence_code(state, near) << 3)
                .collect(),
            a_states,
            near_a_wall,
            b_states,
            near_b_wall,
            shifts,
            tile_cells: ((drift.tile_m / res).round() as i32).max(1),
            doubled_cells: (drift.doubled_m / res).round() as i32,
            shift_cost_cells: drift.shift_cost_m / res,
            drift,
            drift_cells: std::sync::OnceLock::new(),
            b_known,
            b_walls: std::sync::OnceLock::new(),
        }
    }

    /// Metres of B's wall matched on A's walls under `b_in_a` that constrain the transform in
    /// its least constrained direction: the smaller eigenvalue of the summed normal moments of
    /// the matched wall cells. One straight wall, however long, matches along its whole length
    /// under any slide along it; this is what is left of it across the slide (about nothing).
    pub fn constraint_m(&self, b_in_a: &Pose2) -> f64 {
        let map = CellMap::new(self.a.geometry(), self.b.geometry(), b_in_a);
        let mut sum = [0.0f64; 3];
        for wall in self.b_walls.get_or_init(|| wall_cells(self.b)) {
            let Some(ia) = map.index(wall.col, wall.row) else {
                continue;
            };
            if self.a_states[ia] != CellState::Unknown && self.near_a_wall[ia] {
                for (s, m) in sum.iter_mut().zip(wall.normal_moment) {
                    *s += m;
                }
            }
        }
        // The eigenvalues are those of the sum in A's frame: a rotation leaves them.
        let [xx, xy, yy] = sum;
        let least = (xx + yy) / 2.0 - ((xx - yy) / 2.0).hypot(xy);
        least.max(0.0) * self.a.geometry().resolution()
    }

    /// The evidence for `b_in_a` as [`Self::evidence`] counts it, except that the walls are
    /// compared tile by tile (squares of [`DRIFT_TILE_M`] in A's frame), each tile under the small
    /// shift (within [`DRIFT_SHIFT_M`]) that suits it best. Two SLAM runs bend their maps a little
    /// differently, so a right transform leaves some walls a few cells apart, in front of the
    /// other map's copy and so in its free space; within a tile the bend is a shift, and once it
    /// is taken out those walls match. An alias cannot buy its contradictions away like this: a
    /// wall in the open lies metres from any wall, and a shift that moved a tile onto a wall
    /// elsewhere would pull its other walls off theirs.
    pub fn drift_tolerant_evidence(&self, b_in_a: &Pose2) -> Evidence {
        self.rigid_and_drift_tolerant_evidence(b_in_a).1
    }

    /// [`Self::evidence`] and [`Self::drift_tolerant_evidence`] of `b_in_a`.
    pub fn rigid_and_drift_tolerant_evidence(&self, b_in_a: &Pose2) -> (Evidence, Evidence) {
        let rigid = self.evidence(b_in_a);
        (rigid, self.drift_tolerant_from(rigid, b_in_a))
    }

    /// [`Self::drift_tolerant_evidence`] of `b_in_a`, given its rigid evidence.
    pub fn drift_tolerant_from(&self, rigid: Evidence, b_in_a: &Pose2) -> Evidence {
        if self.drift == DriftTolerance::RIGID {
            return rigid;
        }
        let mut e = rigid;
        let (ga, gb) = (self.a.geometry(), self.b.geometry());
        let (wa, ha) = (ga.width() as i32, ga.height() as i32);
        let (wb, hb) = (gb.width() as i32, gb.height() as i32);
        let tile = self.tile_cells;
        let tiles_x = (wa + tile - 1) / tile;
        let tiles = (tiles_x * ((ha + tile - 1) / tile)) as usize;
        let tile_of = |x: i32, y: i32| ((y / tile) * tiles_x + x / tile) as usize;
        let to_a = CellMap::new(ga, gb, b_in_a);
        let to_b = CellMap::new(gb, ga, &b_in_a.inverse());
        let cells = self.drift_cells.get_or_init(|| DriftCells {
            a_walls: occupied_cells(self.a),
            b_walls: occupied_cells(self.b),
            lone_a: lone_walls(self.a, self.drift.lone_blob_m),
            lone_b: lone_walls(self.b, self.drift.lone_blob_m),
        });
        // A's cell under the centre of B's cell (c, r), unshifted: what picks its tile.
        let landing = |c: f64, r: f64| -> Option<(i32, i32)> {
            let (x, y) = to_a.coords(c, r);
            let (x, y) = (x.floor() as i32, y.floor() as i32);
            (x >= 0 && y >= 0 && x < wa && y < ha).then_some((x, y))
        };
        let inside_a = |x: i32, y: i32| x >= 0 && y >= 0 && x < wa && y < ha;
        // What a wall of B landing on A's cell (x, y) meets there.
        let b_wall_meets = |x: i32, y: i32| -> Option<Meets> {
            inside_a(x, y).then(|| {
                let ia = (y * wa + x) as usize;
                meets(self.a_states[ia], self.near_a_wall[ia])
            })
        };
        // What A's wall cell (c, r) meets in B when B is moved by `shift` in A's cells.
        let a_wall_in_b = |c: i32, r: i32, (dx, dy): (i32, i32)| -> Option<Meets> {
            let (x, y) = to_b.coords((c - dx) as f64, (r - dy) as f64);
            let (x, y) = (x.floor() as i32, y.floor() as i32);
            if x < 0 || y < 0 || x >= wb || y >= hb {
                return None;
            }
            let ib = (y * wb + x) as usize;
            Some(meets(self.b_states[ib], self.near_b_wall[ib]))
        };
        // Each tile's shift: the one (nearest first among equals) with the best net wall.
        let ns = self.shifts.len();
        let mut counts = vec![[0u32; 4]; tiles * ns];
        for &(c, r) in &cells.b_walls {
            let Some((x0, y0)) = landing(c as f64, r as f64) else {
                continue;
            };
            let t = tile_of(x0, y0) * ns;
            for (k, &(dx, dy)) in self.shifts.iter().enumerate() {
                match b_wall_meets(x0 + dx, y0 + dy) {
                    Some(Meets::Wall) => counts[t + k][0] += 1,
                    Some(Meets::Free) => counts[t + k][1] += 1,
                    _ => {}
                }
            }
        }
        for &(c, r) in &cells.a_walls {
            let t = tile_of(c, r) * ns;
            for (k, &shift) in self.shifts.iter().enumerate() {
                match a_wall_in_b(c, r, shift) {
                    Some(Meets::Wall) => counts[t + k][2] += 1,
                    Some(Meets::Free) => counts[t + k][3] += 1,
                    _ => {}
                }
            }
        }
        let net =
            |c: &[u32; 4]| (c[0] + c[2]) as f64 / 2.0 - CONTRADICTION_WEIGHT * (c[1] + c[3]) as f64;
        // A shift is a tile's own freedom: it is taken only when it gains more wall than it costs.
        let cost = self.shift_cost_cells;
        let mut shifted_tiles = 0usize;
        let chosen: Vec<(i32, i32)> = counts
            .chunks_exact(ns)
            .map(|per_shift| {
                let (mut best, mut k_best) = (net(&per_shift[0]), 0);
                for (k, c) in per_shift.iter().enumerate().skip(1) {
                    if net(c) - cost > best {
                        (best, k_best) = (net(c) - cost, k);
                    }
                }
                shifted_tiles += usize::from(k_best != 0);
                self.shifts[k_best]
            })
            .collect();
        // The cells under the chosen shifts: agreement, as Birk & Carpin count it, and of the
        // cells that disagree those where the walls agree within their tolerance.
        let mut agreement = Agreement {
            agree: 0,
            disagree: 0,
        };
        let mut beside_walls = 0usize;
        for cell in &self.b_known {
            let Some((x0, y0)) = landing(cell.col, cell.row) else {
                continue;
            };
            let (dx, dy) = chosen[tile_of(x0, y0)];
            let (x, y) = (x0 + dx, y0 + dy);
            if !inside_a(x, y) {
                continue;
            }
            let ia = (y * wa + x) as usize;
            match (self.a_states[ia], cell.state) {
                (CellState::Unknown, _) => {}
                (sa, sb) if sa == sb => agreement.agree += 1,
                (sa, sb) => {
                    agreement.disagree += 1;
                    let beside = match (sa, sb) {
                        (CellState::Free, CellState::Occupied) => self.near_a_wall[ia],
                        (CellState::Occupied, CellState::Free) => decode_evidence(cell.code).1,
                        _ => false,
                    };
                    beside_walls += usize::from(beside);
                }
            }
        }
        e.agreement = agreement;
        e.beside_walls = beside_walls;
        // The walls under the chosen shifts; a wall in the other's free space that lies next to
        // one of its own map's matched walls is that wall seen twice (a doubled wall), not a
        // contradiction.
        let mut matched_b = vec![false; self.b_states.len()];
        let mut matched_a = vec![false; self.a_states.len()];
        let (mut b_free, mut a_free) = (Vec::new(), Vec::new());
        let mut sum = [0usize; 4];
        // Per tile: matched wall cells (both directions) and contradicting ones.
        let mut tile_matched = vec![0usize; tiles];
        let mut tile_in_free = vec![0usize; tiles];
        for &(c, r) in &cells.b_walls {
            let Some((x0, y0)) = landing(c as f64, r as f64) else {
                continue;
            };
            let t = tile_of(x0, y0);
            let (dx, dy) = chosen[t];
            match b_wall_meets(x0 + dx, y0 + dy) {
                Some(Meets::Wall) => {
                    sum[0] += 1;
                    tile_matched[t] += 1;
                    matched_b[(r * wb + c) as usize] = true;
                }
                Some(Meets::Free) => b_free.push((c, r, t)),
                _ => {}
            }
        }
        for &(c, r) in &cells.a_walls {
            let t = tile_of(c, r);
            match a_wall_in_b(c, r, chosen[t]) {
                Some(Meets::Wall) => {
                    sum[2] += 1;
                    tile_matched[t] += 1;
                    matched_a[(r * wa + c) as usize] = true;
                }
                Some(Meets::Free) => a_free.push((c, r, t)),
                _ => {}
            }
        }
        let reach = self.doubled_cells;
        let mut contradicting =
            |cells: &[(i32, i32, usize)], matched: &[bool], w: i32, h: i32, lone: &[bool]| {
                let mut n = 0;
                for &(c, r, t) in cells {
                    let copy = (-reach..=reach).any(|dy| {
                        (-reach..=reach).any(|dx| {
                            let (x, y) = (c + dx, r + dy);
                            dx * dx + dy * dy <= reach * reach
                                && x >= 0
                                && y >= 0
                                && x < w
                                && y < h
                                && matched[(y * w + x) as usize]
                        })
                    });
                    if !lone[(r * w + c) as usize] && !copy {
                        n += 1;
                        tile_in_free[t] += 1;
                    }
                }
                n
            };
        sum[1] = contradicting(&b_free, &matched_b, wb, hb, &cells.lone_b);
        sum[3] = contradicting(&a_free, &matched_a, wa, ha, &cells.lone_a);
        // A disputed tile: its contradictions outweigh its matches (both directions count half).
        for (m, f) in tile_matched.iter().zip(&tile_in_free) {
            if CONTRADICTION_WEIGHT * *f as f64 > *m as f64 / 2.0 {
                e.disputed_matched += m;
                e.disputed_in_free += f;
            }
        }
        // What the shifts cost is paid in matched wall (both directions count half each).
        let paid = (2.0 * cost * shifted_tiles as f64).round() as usize;
        let (pay_b, pay_a) = (paid / 2, paid - paid / 2);
        e.b_walls_matched = sum[0].saturating_sub(pay_b);
        e.b_walls_in_free = sum[1];
        e.a_walls_matched = sum[2].saturating_sub(pay_a);
        e.a_walls_in_free = sum[3];
        e
    }

    /// The evidence for `b_in_a`, the pose of B's frame in A's frame.
    pub fn evidence(&self, b_in_a: &Pose2) -> Evidence {
        let mut e = Evidence {
            agreement: Agreement {
                agree: 0,
                disagree: 0,
            },
            b_walls_matched: 0,
            a_walls_matched: 0,
            b_walls_in_free: 0,
            a_walls_in_free: 0,
            resolution: self.a.geometry().resolution(),
            disputed_matched: 0,
            disputed_in_free: 0,
            beside_walls: 0,
        };
        use CellState::{Free, Occupied, Unknown};
        let map = CellMap::new(self.a.geometry(), self.b.geometry(), b_in_a);
        // Four tallies in turn, so that runs of one code do not wait on their own increments.
        let mut counts = [[0u32; 64]; 4];
        for (k, cell) in self.b_known.iter().enumerate() {
            if let Some(ia) = map.index(cell.col, cell.row) {
                counts[k % 4][usize::from(cell.code | self.a_codes[ia])] += 1;
            }
        }
        for code in 0..64u8 {
            let n: u32 = counts.iter().map(|t| t[usize::from(code)]).sum();
            if n == 0 {
                continue;
            }
            let ((sb, near_b), (sa, near_a)) =
                (decode_evidence(code & 7), decode_evidence(code >> 3));
            match (sb, sa) {
                (_, Unknown) => continue,
                _ if sb == sa => e.agreement.agree += n as usize,
                _ => e.agreement.disagree += n as usize,
            }
            if sb == Occupied {
                if near_a {
                    e.b_walls_matched += n as usize;
                } else if sa == Free {
                    e.b_walls_in_free += n as usize;
                }
            }
            if sa == Occupied {
                if near_b {
                    e.a_walls_matched += n as usize;
                } else if sb == Free {
                    e.a_walls_in_free += n as usize;
                }
            }
        }
        e
    }
}

/// The wall cells of `map`, each with its normal moment (see [`WallCell`]).
fn wall_cells(map: &OccupancyGrid) -> Vec<WallCell> {
    let g = map.geometry();
    let (w, h) = (g.width() as i32, g.height() as i32);
    let states = map.states();
    let occupied = |c: i32, r: i32| {
        c >= 0 && r >= 0 && c < w && r < h && states[(r * w + c) as usize] == CellState::Occupied
    };
    let reach_sq = DIRECTION_RADIUS * DIRECTION_RADIUS;
    (0..states.len())
        .filter(|&i| states[i] == CellState::Occupied)
        .map(|i| {
            let (col, row) = g.col_row(i);
            let (c, r) = (col as i32, row as i32);
            let mut moment = [0.0f64; 3];
            for dy in -DIRECTION_RADIUS..=DIRECTION_RADIUS {
                for dx in -DIRECTION_RADIUS..=DIRECTION_RADIUS {
                    if dx * dx + dy * dy <= reach_sq && occupied(c + dx, r + dy) {
                        let (x, y) = (dx as f64, dy as f64);
                        moment[0] += x * x;
                        moment[1] += x * y;
                        moment[2] += y * y;
                    }
                }
            }
            let [xx, xy, yy] = moment;
            let normal_moment = if xx + yy == 0.0 {
                [0.5, 0.0, 0.5]
            } else {
                // The wall runs along the major axis of the moment; its normal is across.
                let along = 0.5 * (2.0 * xy).atan2(xx - yy);
                let (s, c) = along.sin_cos();
                [s * s, -s * c, c * c]
            };
            WallCell {
                col: col as f64,
                row: row as f64,
                normal_moment,
            }
        })
        .collect()
}

fn near_walls(map: &OccupancyGrid) -> Vec<bool> {
    let g = map.geometry();
    let tolerance_sq = WALL_TOLERANCE_SQ.max((WALL_TOLERANCE_M / g.resolution()).powi(2) as f32);
    let walls: Vec<bool> = map
        .states()
        .iter()
        .map(|s| *s == CellState::Occupied)
        .collect();
    within_squared_distance(g.width(), g.height(), &walls, tolerance_sq)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::grid::GridGeometry;
    use crate::pose::pose;

    /// A 4 × 3 m room at 0.05 m (walls one cell thick, inside free, outside unknown) with a
    /// 1 m wall stub from the middle of its left wall: not symmetric under a half turn.
    fn room() -> OccupancyGrid {
        room_at(0.05)
    }

    /// The room of [`room`] at cells of `res` metres.
    fn room_at(res: f64) -> OccupancyGrid {
        let cells = |m: f64| (m / res).round() as usize;
        let (w, h) = (cells(5.0), cells(4.0));
        let g = GridGeometry::new(res, pose(0.0, 0.0, 0.0), w, h).unwrap();
        let (x0, y0, x1, y1) = (cells(0.5), cells(0.5), cells(4.5), cells(3.5));
        let states: Vec<CellState> = (0..g.len())
            .map(|i| {
                let (c, r) = g.col_row(i);
                let border = (c == x0 || c == x1) && (y0..=y1).contains(&r)
                    || (r == y0 || r == y1) && (x0..=x1).contains(&c);
                let stub = r == cells(2.0) && (x0..x0 + cells(1.0)).contains(&c);
                if border || stub {
                    CellState::Occupied
                } else if c > x0 && c < x1 && r > y0 && r < y1 {
                    CellState::Free
                } else {
                    CellState::Unknown
                }
            })
            .collect();
        OccupancyGrid::from_states(g, &states)
    }

    /// A 7 × 5 m map at 0.05 m whose walls are the cells where `wall(x, y)` holds (x, y in m),
    /// free elsewhere.
    fn drawn(wall: impl Fn(f64, f64) -> bool) -> OccupancyGrid {
        let res = 0.05;
        let g = GridGeometry::new(res, pose(0.0, 0.0, 0.0), 140, 100).unwrap();
        let states: Vec<CellState> = (0..g.len())
            .map(|i| {
                let (c, r) = g.col_row(i);
                if wall((c as f64 + 0.5) * res, (r as f64 + 0.5) * res) {
                    CellState::Occupied
                } else {
                    CellState::Free
                }
            })
            .collect();
        OccupancyGrid::from_states(g, &states)
    }

    #[test]
    fn one_straight_wall_constrains_nothing_across_its_slide_and_a_corner_does() {
        let on = |v: f64, at: f64| (v - at).abs() < 0.025;
        // A wall 6 m long, at a slant: it matches along its length under any slide along it.
        let slant = drawn(|x, y| on(y, 1.0 + 0.4 * x) && (0.5..6.5).contains(&x));
        let v = Verifier::new(&slant, &slant);
        for slide in [0.0, 0.5, 1.0] {
            let along = pose(slide, 0.4 * slide, 0.0);
            let e = v.evidence(&along);
            let c = v.constraint_m(&along);
            assert!(e.matched_wall_m() > 4.0, "slide {slide}: {e:?}");
            assert!(c < 0.3, "slide {slide}: {c} m across");
        }
        // An L of 4 m and 2 m: the short leg holds the slide along the long one.
        let corner = drawn(|x, y| {
            on(y, 1.0) && (1.0..5.0).contains(&x) || on(x, 1.0) && (1.0..3.0).contains(&y)
        });
        let c = Verifier::new(&corner, &corner).constraint_m(&pose(0.0, 0.0, 0.0));
        assert!((1.6..2.2).contains(&c), "{c} m across");
    }

    #[test]
    fn on_fine_cells_walls_a_few_centimetres_off_still_match() {
        // At 2 cm a SLAM map's walls jitter by more than a cell; 5 cm is forgiven, 15 cm is not.
        let map = room_at(0.02);
        let v = Verifier::new(&map, &map);
        let near = v.evidence(&pose(0.04, 0.0, 0.0));
        assert_eq!(near.contradicting_wall_m(), 0.0, "{near:?}");
        assert!(near.matched_wall_m() > 11.5, "{near:?}");
        let far = v.evidence(&pose(0.16, 0.0, 0.0));
        assert!(far.contradicting_wall_m() > 4.0, "{far:?}");
    }

    #[test]
    fn the_true_transform_leaves_no_contradiction_and_a_cell_off_still_matches() {
        let map = room();
        let v = Verifier::new(&map, &map);
        let exact = v.evidence(&pose(0.0, 0.0, 0.0));
        assert_eq!(exact.contradicting_wall_m(), 0.0);
        assert_eq!(exact.wall_match(), 1.0);
        // Perimeter 14 m and the 1 m stub, give or take the corners.
        assert!((exact.matched_wall_m() - 15.0).abs() < 0.3, "{exact:?}");
        let one_cell = v.evidence(&pose(0.05, 0.0, 0.0));
        assert_eq!(one_cell.contradicting_wall_m(), 0.0, "{one_cell:?}");
        // All but the right wall, which lands where A knows nothing.
        assert_eq!(one_cell.wall_match(), 1.0, "{one_cell:?}");
        assert!(one_cell.matched_wall_m() > 11.5, "{one_cell:?}");
        // Three cells off, the walls across the shift stand in the other map's open space.
        let three_cells = v.evidence(&pose(0.15, 0.0, 0.0));
        assert!(three_cells.contradicting_wall_m() > 4.0, "{three_cells:?}");
        assert!(three_cells.wall_match() < 0.8, "{three_cells:?}");
    }

    #[test]
    fn a_half_turn_alias_puts_walls_in_the_open_both_ways() {
        let map = room();
        let v = Verifier::new(&map, &map);
        // The half turn about the room's centre (2.5 m, 2.0 m) maps the walls onto the walls
        // but the stub onto open floor, and the other map's stub into B's open floor.
        let turned = pose(5.0 + 0.05, 4.0 + 0.05, std::f64::consts::PI);
        let e = v.evidence(&turned);
        assert!(e.b_walls_in_free >= 15 && e.a_walls_in_free >= 15, "{e:?}");
        assert!(e.matched_wall_m() > 13.0, "{e:?}");
        let truth = v.evidence(&pose(0.0, 0.0, 0.0));
        assert!(e.matched_wall_m() - 5.0 * e.contradicting_wall_m() < 0.5 * truth.matched_wall_m());
    }

    #[test]
    fn the_figures_hold_across_resolutions() {
        // The same room at twice the cell size (max rule, as the aligner resamples it).
        let fine = room();
        let coarse = crate::merge::align::axis_aligned(&fine, 0.1);
        let at = |a: &OccupancyGrid, b: &OccupancyGrid| {
            Verifier::new(a, b).evidence(&pose(0.0, 0.0, 0.0))
        };
        let (f, c) = (at(&fine, &fine), at(&coarse, &coarse));
        assert!(
            (f.matched_wall_m() - c.matched_wall_m()).abs() < 1.0,
            "{f:?} {c:?}"
        );
        assert!(
            c.wall_match() > 0.99 && c.contradicting_wall_m() == 0.0,
            "{c:?}"
        );
    }
}
