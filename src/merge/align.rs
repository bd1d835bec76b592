//! Pairwise alignment: the rigid transforms that place map B in map A's frame, found without any
//! knowledge of the robots' poses, verified on the maps themselves.
//!
//! 1. Rotation candidates from the Hough spectra of both maps' walls (Carpin 2008), taken at the
//!    coarser input's cell size, each with its half-turn twin (a spectrum repeats every π).
//! 2. For each, a correlative search over every translation that makes the maps overlap, on a
//!    coarse likelihood field of A, by branch and bound (Olson 2009; the SLAM matcher with a
//!    window the size of the maps), keeping a few distinct local maxima.
//! 3. Those ranked again by their two-way evidence on the coarse grids ([`super::verify`]): the
//!    field only sees B's walls, an alias that leaves A's walls in B's open space does not.
//! 4. The best refined: a local search on the coarse field a few degrees wide (the spectra's peaks
//!    can be that far off the rotation of a small overlap), a narrow one and Gauss–Newton on a
//!    field at the coarser input's resolution, and, for those the evidence does not rule out,
//!    Gauss–Newton once more on the finer input's cells with a narrow kernel (sub-cell,
//!    sub-degree). A start the coarse optimum led far astray is also refined from where it was.
//!    The accepted one gets a last search a few degrees wide on those cells.
//! 5. Verification on the grids at the coarser input's cell size: walls of either map confirmed
//!    by the other within a cell (or 5 cm), walls standing in the other's free space, the overlap
//!    area, and the Birk & Carpin acceptance index. Thresholds are areas and lengths in metres, so
//!    they hold across resolutions.
//!
//! "No valid transform" is an answer: when nothing passes, or when two distinct transforms pass
//! with nearly the same score (a symmetric or repetitive map), the pair is not merged.

use super::hough;
use super::verify::{DriftTolerance, Verifier};
use crate::grid::resample::PlacedGrid;
use crate::grid::{CellState, GridGeometry, OccupancyGrid};
use crate::parallel::join;
use crate::pose::{Pose2, angle_distance, normalize_angle, pose, xy_theta};
use crate::slam::correlative::{CorrelativeMatcher, CorrelativeOptions, MotionPrior};
use crate::slam::field::LikelihoodField;
use crate::slam::gauss_newton::{GaussNewtonOptions, GaussNewtonRefiner};
use nalgebra::Point2;
use serde::Serialize;
use std::sync::{Arc, Mutex, OnceLock};

/// Settings of the aligner; the defaults are what the evaluation harness measured.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct AlignOptions {
    /// Cell size of the global search (m); default 2.5 × the coarser input's, within 0.1–0.3 m.
    pub coarse_resolution: Option<f64>,
    /// Rotation peaks taken from the Hough spectra (each also tried turned by π). Default 3.
    pub rotation_peaks: usize,
    /// Local maxima kept per rotation. Default 12.
    pub hypotheses_per_rotation: usize,
    /// Candidates refined at full resolution. Default 10.
    pub refined: usize,
    /// Least acceptance index (agree / (agree + disagree)). Default 0.95.
    pub min_acceptance: f64,
    /// Least share of the walls inside the other map's known area that it confirms. Default 0.85.
    pub min_wall_match: f64,
    /// Least area known in both maps (m²). Default 2.
    pub min_overlap_m2: f64,
    /// Least length of matched wall (m). Default 3.
    pub min_matched_wall_m: f64,
    /// Least score (m of wall, net of contradictions: see [`Hypothesis::score`]). Default 6.
    pub min_score_m: f64,
    /// Least matched wall across the transform's least constrained direction (m; see
    /// [`Hypothesis::constraint_m`]): walls that all run one way cannot fix a slide along them.
    /// Default 1.
    pub min_constraint_m: f64,
    /// A second distinct valid transform scoring at least this share of the best makes the pair
    /// ambiguous (not merged). Default 0.75.
    pub ambiguity_ratio: f64,
    /// How much disagreement between the maps is their SLAM runs' drift, not the transform's
    /// (the final verification only; the search ranks rigidly).
    pub drift: DriftTolerance,
}

impl Default for AlignOptions {
    fn default() -> Self {
        Self {
            coarse_resolution: None,
            rotation_peaks: 3,
            hypotheses_per_rotation: 12,
            refined: 10,
            min_acceptance: 0.95,
            min_wall_match: 0.85,
            min_overlap_m2: 2.0,
            min_matched_wall_m: 3.0,
            min_score_m: 6.0,
            min_constraint_m: 1.0,
            ambiguity_ratio: 0.75,
            drift: DriftTolerance::default(),
        }
    }
}

/// One candidate transform with its verification figures.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct Hypothesis {
    /// Pose of B's frame in A's frame.
    #[serde(skip)]
    pub transform: Pose2,
    /// x of the transform (m).
    pub x: f64,
    /// y of the transform (m).
    pub y: f64,
    /// θ of the transform (rad).
    pub theta: f64,
    /// Birk & Carpin acceptance index over the cells known in both.
    pub acceptance: f64,
    /// Cells known in both, counted at the coarser input's cell size.
    pub overlap_cells: usize,
    /// Area known in both (m²).
    pub overlap_m2: f64,
    /// Share of the walls, of both maps, inside the other's known area that the other confirms
    /// (within a cell, or 5 cm).
    pub wall_match: f64,
    /// Length of wall the maps share (m).
    pub matched_wall_m: f64,
    /// Length of wall, of either map, standing in the other's free space (m).
    pub contradicting_wall_m: f64,
    /// Metres of B's matched wall across the transform's least constrained direction (one
    /// straight wall: about none, whatever its length; see [`Verifier::constraint_m`]).
    pub constraint_m: f64,
    /// What ranks hypotheses: metres of shared wall less ten times the metres of contradicting
    /// wall (see [`super::verify`]), the walls compared with the drift tolerance.
    pub score: f64,
    /// Passes every threshold, the walls compared with the drift tolerance (which asks twice the
    /// least score).
    pub valid: bool,
    /// The score with the walls compared rigidly, cell for cell.
    pub rigid_score: f64,
    /// Passes every threshold with the walls compared rigidly.
    pub rigid_valid: bool,
    /// Share of the compared wall in disputed tiles (where contradictions outweigh matches),
    /// under the drift tolerance; 0 when it was not counted.
    pub disputed_share: f64,
    /// Whether the verdict rests on the undisputed tiles alone (see [`super::verify`]).
    pub regional: bool,
    /// Whether the verdict counted the cells where one map's wall lies beside the other's as
    /// agreeing (`acceptance` is then that count's; see [`verify`]).
    pub beside_walls: bool,
    /// Mean likelihood-field value of B's walls on A's finest field (what refinement maximised).
    pub fit: f64,
    /// What the search that proposed it scored its start: the mean coarse-field value of B's
    /// sampled walls (0 for a transform refined from elsewhere).
    pub search_fit: f64,
}

impl Hypothesis {
    /// Whether this refinement of a basin should stand for it instead of `other` (two starts
    /// refined into one basin, or a polish of `other`). A pose that passes on stricter terms
    /// stands first: rigidly over only under the drift tolerance, then as a whole over only by
    /// region. Past that, within a basin the verification figures cannot tell a degree apart and
    /// the fit on the finest field can, so the fit decides, unless the verification scores
    /// differ by [`SCORE_DOMINANCE`] or more: a drifted real map can hold its best fit a degree
    /// off the pose where its walls agree (fhw, pieces 0 and 3 of the real-map benchmark's seed
    /// 8: fit 0.321 and 39 m of net wall against fit 0.233 and 157 m, the second within 0.03° of
    /// the truth refined on the walls).
    pub fn supersedes(&self, other: &Hypothesis) -> bool {
        // Scores are compared like with like. A rigid score counts cells that agree exactly; a
        // tolerant one also counts walls that agree after a shift. So the tolerant score is the
        // larger, and it is not counted at all for a hypothesis that passes rigidly. When only
        // one of the two passes rigidly, the verdict reads rigid figures (as `decide` does),
        // and that one stands.
        if self.rigid_valid != other.rigid_valid {
            return self.rigid_valid;
        }
        let rigid = self.rigid_valid;
        let (mine_valid, mine) = self.judged(rigid);
        let (theirs_valid, theirs) = other.judged(rigid);
        // Likewise a pose whose walls pass as a whole stands over one that passes only once its
        // disputed tiles are set aside; a regional score leaves those tiles out, so it is no
        // like for the other's either. On the real-map benchmark the whole pose lay nearer the
        // corrected poses each time they differed (fhw, seeds 1, 2 and 5: 0.19 m RMS against
        // 0.41 m, 0.24 against 0.38, 0.19 against 0.36), the regional one having the better fit.
        // The same holds of a pose that passes only with walls beside walls counted as agreeing.
        let lenient = |h: &Hypothesis| h.regional || h.beside_walls;
        if mine_valid && theirs_valid && lenient(self) != lenient(other) {
            return !lenient(self);
        }
        if mine_valid && mine >= SCORE_DOMINANCE * theirs && mine > theirs {
            return true;
        }
        if theirs_valid && theirs >= SCORE_DOMINANCE * mine && theirs > mine {
            return false;
        }
        self.fit > other.fit
    }

    /// Whether it passes, and its score, as a verdict reads them: rigidly, or with the drift
    /// tolerance (see [`Alignment::rigid`]).
    pub fn judged(&self, rigid: bool) -> (bool, f64) {
        if rigid {
            (self.rigid_valid, self.rigid_score)
        } else {
            (self.valid, self.score)
        }
    }
}

/// The verdict on a pair.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
#[serde(rename_all = "snake_case")]
pub enum AlignStatus {
    /// One transform passed, clearly better than any other.
    Aligned,
    /// Several distinct transforms passed with similar scores.
    Ambiguous,
    /// Nothing passed verification.
    Rejected,
}

/// The result of aligning B to A.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Alignment {
    /// The verdict.
    pub status: AlignStatus,
    /// Distinct hypotheses, best first.
    pub hypotheses: Vec<Hypothesis>,
    /// Why, in a sentence.
    pub reason: String,
    /// The verdict read the figures counted rigidly: some hypothesis passed that way, so the maps
    /// agree cell for cell and there is no drift to excuse (the tolerance would only blur the
    /// small differences that tell a symmetric map's aliases apart). Otherwise the figures with
    /// the drift tolerance decided.
    pub rigid: bool,
}

impl Alignment {
    /// The accepted transform (pose of B's frame in A's frame), if any.
    pub fn transform(&self) -> Option<Pose2> {
        (self.status == AlignStatus::Aligned).then(|| self.hypotheses[0].transform)
    }
}

/// A copy of `grid` on an axis-aligned grid of `resolution` in the grid's own frame, covering it
/// (max rule: a wall one source cell thin survives).
pub fn axis_aligned(grid: &OccupancyGrid, resolution: f64) -> OccupancyGrid {
    let (lo, hi) = grid.geometry().bounds();
    let (x0, y0, x1, y1) = (lo.x, lo.y, hi.x, hi.y);
    let target = GridGeometry::new(
        resolution,
        pose(x0, y0, 0.0),
        ((x1 - x0) / resolution - 1e-9).ceil().max(1.0) as usize,
        ((y1 - y0) / resolution - 1e-9).ceil().max(1.0) as usize,
    )
    .expect("a positive resolution and finite corners");
    let g = grid.geometry();
    let ratio = resolution / g.resolution();
    let k = ratio.round();
    // A saved map is axis aligned already: at a whole multiple of its cells, each target cell is
    // a block of them, and the looks of the general resampling are exactly the block's cells.
    let states = if g.origin_yaw() == 0.0 && k >= 1.0 && (ratio - k).abs() < 1e-9 {
        block_max(grid, k as usize, &target)
    } else {
        PlacedGrid::unmoved(grid).states_on(&target)
    };
    OccupancyGrid::from_states(target, &states)
}

/// The max rule over blocks of `k` × `k` cells of `grid` (axis aligned), on `target`: the grid
/// `k` times coarser with the same origin.
fn block_max(grid: &OccupancyGrid, k: usize, target: &GridGeometry) -> Vec<CellState> {
    let g = grid.geometry();
    let source = grid.states();
    if k == 1 && target.width() == g.width() && target.height() == g.height() {
        return source;
    }
    let mut out = vec![CellState::Unknown; target.len()];
    let width = target.width();
    for (row, line) in source.chunks_exact(g.width()).enumerate() {
        let to = &mut out[(row / k) * width..(row / k + 1) * width];
        for (cell, block) in to.iter_mut().zip(line.chunks(k)) {
            *cell = block
                .iter()
                .fold(*cell, |m, &s| crate::grid::resample::max_rule(m, s));
        }
    }
    out
}

/// Centres of the `resolution` cells holding at least one occupied cell of `grid` (its frame), in
/// the order the grid's cells first reach them.
pub fn wall_points(grid: &OccupancyGrid, resolution: f64) -> Vec<Point2<f64>> {
    let g = grid.geometry();
    let key_of = |i: usize| {
        let (c, r) = g.col_row(i);
        let p = g.cell_center(c, r);
        (
            (p.x / resolution).floor() as i64,
            (p.y / resolution).floor() as i64,
        )
    };
    let keys: Vec<(i64, i64)> = (0..g.len())
        .filter(|&i| grid.state(i) == CellState::Occupied)
        .map(key_of)
        .collect();
    if keys.is_empty() {
        return Vec::new();
    }
    // Which keys are taken, on a bitmap over the keys' bounding box (a hash set per map was a
    // tenth of a re-estimation's time).
    let (lo, hi) = keys.iter().fold(
        ((i64::MAX, i64::MAX), (i64::MIN, i64::MIN)),
        |(lo, hi), &(x, y)| ((lo.0.min(x), lo.1.min(y)), (hi.0.max(x), hi.1.max(y))),
    );
    let span = (hi.0 - lo.0 + 1) as usize;
    let mut seen = vec![false; span * (hi.1 - lo.1 + 1) as usize];
    let mut out = Vec::new();
    for (x, y) in keys {
        let slot = &mut seen[(y - lo.1) as usize * span + (x - lo.0) as usize];
        if !*slot {
            *slot = true;
            out.push(Point2::new(
                (x as f64 + 0.5) * resolution,
                (y as f64 + 0.5) * resolution,
            ));
        }
    }
    out
}

/// At most `n` of `points`, evenly spread through the list.
fn evenly(points: &[Point2<f64>], n: usize) -> Vec<Point2<f64>> {
    let stride = points.len().div_ceil(n.max(1)).max(1);
    points.iter().step_by(stride).copied().collect()
}

fn bounding_box(points: &[Point2<f64>]) -> (Point2<f64>, Point2<f64>) {
    let mut lo = Point2::new(f64::MAX, f64::MAX);
    let mut hi = Point2::new(f64::MIN, f64::MIN);
    for p in points {
        lo = Point2::new(lo.x.min(p.x), lo.y.min(p.y));
        hi = Point2::new(hi.x.max(p.x), hi.y.max(p.y));
    }
    (lo, hi)
}

/// How many times another refinement's verification score must be for it to win within a
/// basin whatever the fits say (see [`Hypothesis::supersedes`]).
const SCORE_DOMINANCE: f64 = 2.0;
const SPECTRUM_BINS: usize = 180;
/// One spectrum bin (rad).
const BIN: f64 = std::f64::consts::PI / SPECTRUM_BINS as f64;
const COARSE_MIN: f64 = 0.1;
/// The global search's cells at most (m): a third of a doorway, or the doors and corridors that
/// tell one part of a building from another blur away.
const COARSE_MAX: f64 = 0.3;
/// Wall points the Hough spectra use at most.
const SPECTRUM_POINTS: usize = 4000;
/// Wall points the last refinement uses at most.
const NATIVE_POINTS: usize = 3000;
/// Wall points the global search uses at most (the harness measured no loss from 300 to 100).
const GLOBAL_SEARCH_POINTS: usize = 100;
/// The global search's rotation step at least (rad).
const GLOBAL_STEP: f64 = BIN / 2.0;
/// Wall points the local refinement search uses at most.
const LOCAL_SEARCH_POINTS: usize = 300;
/// Levels of the coarse field's pyramid at most (blocks of 2^8 cells: 25 m at 0.1 m).
const MAX_DEPTH: usize = 8;
/// How far around a hint or a known transform the search looks (m, rad).
const NEAR_WINDOW_M: f64 = 1.0;
const NEAR_WINDOW_RAD: f64 = 5.0 * std::f64::consts::PI / 180.0;
/// Kernel width (σ, in cells of the coarser input) of the last refinement, on the finer input's
/// cells: narrower than the search's, for sub-cell precision once in the basin (the harness,
/// seed 1, 224 cases, against 1.5: 123 successes instead of 118, 4 wrong merges instead of 6).
const NATIVE_SIGMA: f64 = 0.7;
/// Least distance between two rotation candidates (spectrum bins of 1°): nearer ones are one
/// peak, which the local search on the coarse field (±[`COARSE_LOCAL_BINS`]) covers.
const PEAK_SEPARATION_BINS: usize = 5;
/// Half-width (spectrum bins of 1°) of the accepted hypothesis's last search, on the finer
/// input's cells: the wider kernel before it can settle a degree or two off the narrow one's
/// optimum (twice-coarser views of a small overlap).
const NATIVE_LOCAL_BINS: f64 = 2.5;
/// Half-width (spectrum bins of 1°) of the local search on the coarse field.
const COARSE_LOCAL_BINS: f64 = 3.0;
/// How far the coarse field's local optimum must lie from a start (spectrum bins of 1°, coarse
/// cells) for the start to be settled as well when the optimum fails. On design seeds 1-8 of the
/// harness the outcomes equal those of settling every failed start; on seed 3 alone, run twice,
/// the harness took 12 % longer than without the second settling, against 27 % for every start.
const FAR_TURN_BINS: f64 = 0.75;
const FAR_SHIFT_CELLS: f64 = 1.5;
/// What a wall point of B costs where A knows free space, against 1 for a point on A's wall.
const FREE_PENALTY: f32 = 0.5;
/// How far from A's walls (kernel widths, i.e. coarse cells) a point of B on A's free space
/// starts to cost.
const FREE_BEYOND: f64 = 1.5;
/// How many times the least score a hypothesis needs when its walls are compared with the drift
/// tolerance (the real-map benchmark's tolerant merges score 18 m and more; the synthetic
/// harness's aliases that only the tolerance lets pass, 6–8 m).
const TOLERANT_SCORE_FACTOR: f64 = 2.0;
/// Rigid figures below which the drift tolerance is not tried: a bend of a few centimetres
/// leaves most cells agreeing and most walls matched (the real-map benchmark's right transforms
/// have acceptance 0.92–0.99 and wall match 0.72–0.94 counted rigidly).
const TOLERANT_MIN_ACCEPTANCE: f64 = 0.85;
/// The largest share of the compared wall that disputed tiles may hold for a verdict on the
/// undisputed tiles alone.
const MAX_DISPUTED_SHARE: f64 = 0.2;
/// How many times the least score the undisputed tiles must hold.
const REGIONAL_SCORE_FACTOR: f64 = 3.0;
/// How many times the least score a verdict needs that sets disputed tiles aside and counts walls
/// beside walls as agreeing, both.
const BOTH_SCORE_FACTOR: f64 = 4.0;
const TOLERANT_MIN_WALL_MATCH: f64 = 0.6;
const NO_PRIOR: MotionPrior = MotionPrior {
    sigma_m: 1e9,
    sigma_rad: 1e9,
};

/// A correlative search over ± `linear_window` m and ± `angular_window` rad, without a prior.
fn matcher(linear_window: f64, angular_window: f64) -> CorrelativeMatcher {
    CorrelativeMatcher::new(CorrelativeOptions {
        linear_window,
        angular_window,
        min_score: 0.0,
        min_angular_step: 0.0,
    })
}

/// Aligns `b` to `a`. `hint`, a guess of the pose of B's frame in A's frame (a rendezvous), is
/// searched around first (as [`align_near`] does) and verified like any other candidate; only
/// when nothing near it is accepted does the global search run, the hint among its candidates.
/// A rendezvous measures the transform, so an alias far from it is no rival for a transform
/// near it that the maps confirm, and the global search would cost four times the near one.
/// Both maps need walls; callers check.
pub fn align(
    a: &OccupancyGrid,
    b: &OccupancyGrid,
    options: &AlignOptions,
    hint: Option<Pose2>,
) -> Alignment {
    let (a, b) = PreparedMap::pair(a, b, options);
    align_prepared(&a, &b, options, hint)
}

/// [`align`] on maps prepared already (see [`PreparedMap`]).
pub fn align_prepared(
    a: &PreparedMap,
    b: &PreparedMap,
    options: &AlignOptions,
    hint: Option<Pose2>,
) -> Alignment {
    if let Some(h) = hint {
        let near = align_searching(a, b, options, Some(h), false);
        if near.status == AlignStatus::Aligned {
            return near;
        }
    }
    align_searching(a, b, options, hint, true)
}

/// Re-estimates a known transform `guess` (pose of B's frame in A's frame): the search looks
/// only around it (±1 m, ±5°), then refines and verifies as [`align`] does. For a pair whose
/// transform is already established and whose maps have grown since.
pub fn align_near(
    a: &OccupancyGrid,
    b: &OccupancyGrid,
    options: &AlignOptions,
    guess: &Pose2,
) -> Alignment {
    let (a, b) = PreparedMap::pair(a, b, options);
    align_near_prepared(&a, &b, options, guess)
}

/// [`align_near`] on maps prepared already.
pub fn align_near_prepared(
    a: &PreparedMap,
    b: &PreparedMap,
    options: &AlignOptions,
    guess: &Pose2,
) -> Alignment {
    align_searching(a, b, options, Some(*guess), false)
}

/// `transform` (pose of B's frame in A's frame) refined by Gauss–Newton on the finer input's cells
/// alone and verified: what the two maps say of a transform known from elsewhere (the harness's
/// judge of its answers). `None` when a map has almost no walls.
pub fn refine_at(
    a: &OccupancyGrid,
    b: &OccupancyGrid,
    options: &AlignOptions,
    transform: &Pose2,
) -> Option<Hypothesis> {
    let (a, b) = PreparedMap::pair(a, b, options);
    let pair = Pair::new(&a, &b, options, false)?;
    Some(pair.precise(&(transform * pair.to_centre)))
}

fn align_searching(
    a: &PreparedMap,
    b: &PreparedMap,
    options: &AlignOptions,
    hint: Option<Pose2>,
    global_search: bool,
) -> Alignment {
    let Some(pair) = Pair::new(a, b, options, global_search) else {
        return Alignment {
            status: AlignStatus::Rejected,
            hypotheses: Vec::new(),
            reason: "a map has almost no walls to align".into(),
            rigid: false,
        };
    };
    let candidates = pair.candidates(hint);
    // Refined on the machine's cores, then merged into basins in the candidates' order.
    let refined = crate::parallel::map(&candidates, |(start, search_fit)| Hypothesis {
        search_fit: *search_fit,
        ..pair.refine(start)
    });
    let mut hypotheses: Vec<Hypothesis> = Vec::new();
    for h in refined {
        let duplicate = hypotheses.iter_mut().find(|o| {
            (o.transform.translation.vector - h.transform.translation.vector).norm()
                < 2.0 * pair.coarse
                && angle_distance(o.theta, h.theta) < 2f64.to_radians()
        });
        match duplicate {
            Some(o) if !h.supersedes(o) => {}
            Some(o) => *o = h,
            None => hypotheses.push(h),
        }
    }
    let mut alignment = decide(hypotheses, options);
    if alignment.status == AlignStatus::Aligned {
        let best = &mut alignment.hypotheses[0];
        let polished = pair.polish(best);
        if polished.judged(alignment.rigid).0 && polished.supersedes(best) {
            *best = Hypothesis {
                search_fit: best.search_fit,
                ..polished
            };
        }
    }
    alignment
}

/// The verdict on a pair's refined hypotheses.
fn decide(mut hypotheses: Vec<Hypothesis>, options: &AlignOptions) -> Alignment {
    let rigid = hypotheses.iter().any(|h| h.rigid_valid);
    hypotheses.sort_by(|x, y| {
        let (x, y) = (x.judged(rigid), y.judged(rigid));
        y.0.cmp(&x.0).then(y.1.total_cmp(&x.1))
    });
    let valid: Vec<(f64, &Hypothesis)> = hypotheses
        .iter()
        .filter(|h| h.judged(rigid).0)
        .map(|h| (h.judged(rigid).1, h))
        .collect();
    let (status, reason) = match valid.as_slice() {
        [] => (
            AlignStatus::Rejected,
            match hypotheses.first() {
                Some(h) => format!(
                    "no transform passed verification (best: acceptance {:.3}, wall match {:.2}, overlap {:.1} m², matched wall {:.1} m, {:.1} m across its weakest direction)",
                    h.acceptance, h.wall_match, h.overlap_m2, h.matched_wall_m, h.constraint_m
                ),
                None => "no candidate transform".into(),
            },
        ),
        [(best, _), (second, _), ..] if *second >= options.ambiguity_ratio * best => (
            AlignStatus::Ambiguous,
            format!(
                "two distinct transforms fit almost equally (scores {best:.2} and {second:.2}): the maps are ambiguous"
            ),
        ),
        [(_, best), ..] => (
            AlignStatus::Aligned,
            format!(
                "acceptance {:.3}, wall match {:.2}, overlap {:.1} m²",
                best.acceptance, best.wall_match, best.overlap_m2
            ),
        ),
    };
    Alignment {
        status,
        hypotheses,
        reason,
        rigid,
    }
}

/// The cell sizes a pair is compared at: the global search's (`coarse`) and the coarser input's
/// (`fine`), so that the evidence compares like with like.
pub fn cell_sizes(a: &OccupancyGrid, b: &OccupancyGrid, options: &AlignOptions) -> (f64, f64) {
    let fine = a.geometry().resolution().max(b.geometry().resolution());
    let coarse = options
        .coarse_resolution
        .unwrap_or((2.5 * fine).clamp(COARSE_MIN, COARSE_MAX.max(fine)));
    (coarse, fine)
}

/// One map made ready to be aligned at a pair's cell sizes ([`cell_sizes`]): its known part, its
/// grids at both sizes, and what a pair reads of it as A (likelihood fields) or as B (wall
/// points), each made when first asked and then kept. Everything here depends on the map and the
/// cell sizes alone, so a map in several pairs (every merger of a round aligns each of its maps
/// with every other) is prepared once for all of them, with the same results.
pub struct PreparedMap {
    /// The known part (saved maps are mostly unexplored: the work scales with the grids' area).
    map: OccupancyGrid,
    coarse: f64,
    fine: f64,
    coarse_grid: OccupancyGrid,
    fine_grid: OccupancyGrid,
    /// Its wall points, each kind made once (see [`Walls`]).
    walls: [OnceLock<Vec<Point2<f64>>>; Walls::KINDS],
    /// A's coarse field (free space penalised, frozen), by pyramid depth; its fine field; its
    /// field on the pair's finer cells, by that cell size (bits of the f64).
    fields_coarse: Memo<usize, LikelihoodField>,
    field_fine: OnceLock<LikelihoodField>,
    fields_native: Memo<u64, LikelihoodField>,
}

/// The wall points a pair reads of a map: of its coarse grid (A's extent), of the map at the
/// coarse and the fine cells (B's search points), of its fine grid (A's spectrum) and of the map
/// at its own cells (B's last refinement).
#[derive(Clone, Copy)]
enum Walls {
    OfCoarseGrid,
    AtCoarse,
    AtFine,
    OfFineGrid,
    AtOwnCells,
}

impl Walls {
    const KINDS: usize = 5;
}

/// Values made once per key and shared: the first caller of a key makes its value while callers
/// of other keys go on (the lock is held only to find the key's slot), and callers of the same key
/// wait for it. For the few keys at hand: a map's fields by depth or cell size, a merge's maps.
struct Memo<K, V>(Mutex<Vec<(K, Slot<V>)>>);

/// One key's value, made by whoever gets to it first.
type Slot<V> = Arc<OnceLock<Arc<V>>>;

impl<K: PartialEq, V> Memo<K, V> {
    fn new() -> Self {
        Self(Mutex::new(Vec::new()))
    }

    fn get_or(&self, key: K, make: impl FnOnce() -> V) -> Arc<V> {
        let slot = {
            let mut slots = self.0.lock().unwrap_or_else(|e| e.into_inner());
            match slots.iter().find(|(k, _)| *k == key) {
                Some((_, slot)) => slot.clone(),
                None => {
                    let slot = Arc::new(OnceLock::new());
                    slots.push((key, slot.clone()));
                    slot
                }
            }
        };
        slot.get_or_init(|| Arc::new(make())).clone()
    }
}

impl PreparedMap {
    /// `map` made ready for pairs compared at `coarse` and `fine` cells.
    pub fn new(map: &OccupancyGrid, coarse: f64, fine: f64) -> Self {
        let map = map.cropped(1);
        Self {
            coarse_grid: axis_aligned(&map, coarse),
            fine_grid: axis_aligned(&map, fine),
            map,
            coarse,
            fine,
            walls: Default::default(),
            fields_coarse: Memo::new(),
            field_fine: OnceLock::new(),
            fields_native: Memo::new(),
        }
    }

    /// Both maps of a pair, prepared at its cell sizes.
    pub fn pair(a: &OccupancyGrid, b: &OccupancyGrid, options: &AlignOptions) -> (Self, Self) {
        let (coarse, fine) = cell_sizes(a, b, options);
        crate::parallel::join(|| Self::new(a, coarse, fine), || Self::new(b, coarse, fine))
    }

    /// The cell sizes it was prepared at.
    pub fn cell_sizes(&self) -> (f64, f64) {
        (self.coarse, self.fine)
    }

    fn walls(&self, kind: Walls) -> &[Point2<f64>] {
        self.walls[kind as usize].get_or_init(|| match kind {
            Walls::OfCoarseGrid => wall_points(&self.coarse_grid, self.coarse),
            Walls::AtCoarse => wall_points(&self.map, self.coarse),
            Walls::AtFine => wall_points(&self.map, self.fine),
            Walls::OfFineGrid => wall_points(&self.fine_grid, self.fine),
            Walls::AtOwnCells => wall_points(&self.map, self.map.geometry().resolution()),
        })
    }

    /// The coarse field with a pyramid of `depth` levels, free space penalised, frozen.
    fn field_coarse(&self, depth: usize) -> Arc<LikelihoodField> {
        self.fields_coarse.get_or(depth, || {
            let mut field = LikelihoodField::of_map(&self.coarse_grid, 1.0, depth);
            field.penalise_free(&self.coarse_grid, FREE_PENALTY, FREE_BEYOND);
            field.freeze();
            field
        })
    }

    /// The fine field, frozen: the narrow searches on it then bound each block with one look-up
    /// instead of four, and tighter (the native field's search is too small to pay for it).
    fn field_fine(&self) -> &LikelihoodField {
        self.field_fine.get_or_init(|| {
            let mut field = LikelihoodField::of_map(&self.fine_grid, 1.5, 3);
            field.freeze();
            field
        })
    }

    /// The field the last refinement runs on: on the pair's finer input's cells (`finest`), the
    /// same kernel width in metres as the narrow kernel at the coarser input's.
    fn field_native(&self, finest: f64) -> Arc<LikelihoodField> {
        self.fields_native.get_or(finest.to_bits(), || {
            let resampled;
            let grid = if finest == self.fine {
                &self.fine_grid
            } else {
                resampled = axis_aligned(&self.map, finest);
                &resampled
            };
            LikelihoodField::of_map(grid, NATIVE_SIGMA * self.fine / finest, 2)
        })
    }
}

/// Maps prepared for alignment, shared by the pairs they are in: in a merge of several maps each
/// is in a pair with every other (and in a round of the exchange, at every merger that holds it),
/// and its preparation is made once, by the first pair that asks (the others wait for it).
/// Keyed by what tells the caller's maps apart (the exchange: a map's fingerprint; a merge: its
/// index) and by the cell sizes, which is all a preparation depends on.
pub struct PreparedMaps(Memo<(u64, u64, u64), PreparedMap>);

impl Default for PreparedMaps {
    fn default() -> Self {
        Self(Memo::new())
    }
}

impl PreparedMaps {
    /// `map`, which `key` stands for, prepared at `sizes` (coarse, fine: [`cell_sizes`]).
    pub fn get(&self, map: &OccupancyGrid, key: u64, sizes: (f64, f64)) -> Arc<PreparedMap> {
        self.0
            .get_or((key, sizes.0.to_bits(), sizes.1.to_bits()), || {
                PreparedMap::new(map, sizes.0, sizes.1)
            })
    }
}

/// Two maps made ready for the search: A's likelihood fields, B's wall points, the rotations worth
/// searching and the verifiers. Every pose a method takes or returns is of B's centre frame in A's
/// frame: B turns about its own centre, since about its frame origin (a map corner, often metres
/// away) a small rotation drags a large translation with it, which would cost the global search
/// finer rotation steps and cut the local window and Gauss–Newton short.
struct Pair<'a> {
    options: &'a AlignOptions,
    /// Over every overlapping translation and the spectra's rotations, or only near a guess.
    global: bool,
    /// The cell sizes compared at.
    coarse: f64,
    fine: f64,
    /// The Hough rotations, each with its half-turn twin (none when only a guess is refined).
    rotations: Vec<f64>,
    a_centre: Point2<f64>,
    /// B's centre frame in B's frame.
    to_centre: Pose2,
    /// B's frame in B's centre frame.
    from_centre: Pose2,
    /// Half the span of translations that make the maps overlap at all (m).
    reach: f64,
    field_coarse: Arc<LikelihoodField>,
    field_fine: &'a LikelihoodField,
    field_native: Arc<LikelihoodField>,
    /// B's walls in its centre frame: an even subset at the coarse cells (the global search),
    /// all of them there (a hint's search), a subset at the fine cells and one at B's own cells.
    search_c: Vec<Point2<f64>>,
    coarse_c: Vec<Point2<f64>>,
    fine_c: Vec<Point2<f64>>,
    native_c: Vec<Point2<f64>>,
    /// B's walls at its own cells, the local search's subset.
    native_search_c: Vec<Point2<f64>>,
    coarse_verifier: Verifier<'a>,
    verifier: Verifier<'a>,
    refiner: GaussNewtonRefiner,
}

impl<'a> Pair<'a> {
    /// `None` when a map has (almost) no walls.
    fn new(
        a: &'a PreparedMap,
        b: &'a PreparedMap,
        options: &'a AlignOptions,
        global_search: bool,
    ) -> Option<Self> {
        debug_assert_eq!(a.cell_sizes(), b.cell_sizes(), "one pair's cell sizes");
        let (coarse, fine) = (a.coarse, a.fine);
        let (pa, (pb_coarse, pb_fine)) = join(
            || a.walls(Walls::OfCoarseGrid),
            || (b.walls(Walls::AtCoarse), b.walls(Walls::AtFine)),
        );
        if pa.len() < 3 || pb_coarse.len() < 3 {
            return None;
        }
        let (a_lo, a_hi) = bounding_box(pa);
        let (b_lo, b_hi) = bounding_box(pb_coarse);
        let a_centre = Point2::from((a_lo.coords + a_hi.coords) / 2.0);
        let b_centre = Point2::from((b_lo.coords + b_hi.coords) / 2.0);
        // Any overlap at all keeps the centres within half the summed diagonals.
        let reach = ((a_hi - a_lo).norm() + (b_hi - b_lo).norm()) / 2.0 + coarse;
        let window_cells = if global_search {
            (reach / coarse).ceil() as usize
        } else {
            (NEAR_WINDOW_M / coarse).ceil() as usize
        };
        let depth = (usize::BITS - (2 * window_cells + 1).leading_zeros()) as usize;
        // The last refinement runs on the finer input's cells, with B's wall cells at its own
        // size: the coarser map's cells quantise, their mean does not.
        let finest = a
            .map
            .geometry()
            .resolution()
            .min(b.map.geometry().resolution());
        // A's fields on one side; B's points, the rotations and the verifiers on the other.
        let ((field_coarse, (field_fine, field_native)), (pb_native, rotations, verifiers)) = join(
            || {
                join(
                    || a.field_coarse(depth.min(MAX_DEPTH)),
                    || join(|| a.field_fine(), || a.field_native(finest)),
                )
            },
            || {
                let pb_native = evenly(b.walls(Walls::AtOwnCells), NATIVE_POINTS);
                let rotations = if global_search {
                    // The spectra's peaks and their half-turn twins.
                    let spectrum = |p: &[Point2<f64>], c: Point2<f64>| {
                        let centred: Vec<Point2<f64>> = evenly(p, SPECTRUM_POINTS)
                            .iter()
                            .map(|q| Point2::from(q - c))
                            .collect();
                        hough::spectrum(&centred, SPECTRUM_BINS, fine)
                    };
                    let sa = spectrum(a.walls(Walls::OfFineGrid), a_centre);
                    let sb = spectrum(pb_fine, b_centre);
                    hough::rotation_candidates(
                        &sa,
                        &sb,
                        options.rotation_peaks,
                        PEAK_SEPARATION_BINS,
                    )
                    .into_iter()
                    .flat_map(|(phi, _)| [phi, phi + std::f64::consts::PI])
                    .collect()
                } else {
                    Vec::new()
                };
                let verifiers = join(
                    || {
                        Verifier::with_tolerance(
                            &a.coarse_grid,
                            &b.coarse_grid,
                            DriftTolerance::RIGID,
                        )
                    },
                    || Verifier::with_tolerance(&a.fine_grid, &b.fine_grid, options.drift),
                );
                (pb_native, rotations, verifiers)
            },
        );
        let (coarse_verifier, verifier) = verifiers;
        let to_centre = pose(b_centre.x, b_centre.y, 0.0);
        let from_centre = to_centre.inverse();
        let centred =
            |p: &[Point2<f64>]| -> Vec<Point2<f64>> { p.iter().map(|q| from_centre * q).collect() };
        Some(Self {
            options,
            global: global_search,
            coarse,
            fine,
            rotations,
            a_centre,
            to_centre,
            from_centre,
            reach,
            field_coarse,
            field_fine,
            field_native,
            // The global search's cost grows with the points; an even subset keeps its shape.
            search_c: centred(&evenly(pb_coarse, GLOBAL_SEARCH_POINTS)),
            coarse_c: centred(pb_coarse),
            fine_c: centred(&evenly(pb_fine, LOCAL_SEARCH_POINTS)),
            native_search_c: centred(&evenly(&pb_native, LOCAL_SEARCH_POINTS)),
            native_c: centred(&pb_native),
            coarse_verifier,
            verifier,
            refiner: GaussNewtonRefiner::new(GaussNewtonOptions {
                max_shift: coarse,
                iterations: 30,
                tolerance: 1e-6,
                stop_when_cost_rises: true,
            }),
        })
    }

    /// Starting poses worth refining, best first: in a global search, the best few distinct
    /// translations of each rotation (and of the hint's) by branch and bound on the coarse field;
    /// the best near `hint`; all ranked by their two-way evidence on the coarse grids, those that
    /// overlap too little last. The coarse field only sees B's walls; an alias that puts A's walls
    /// in B's open space scores as well there.
    fn candidates(&self, hint: Option<Pose2>) -> Vec<(Pose2, f64)> {
        let global = CorrelativeMatcher::new(CorrelativeOptions {
            linear_window: self.reach,
            angular_window: BIN / 2.0,
            min_score: 0.0,
            min_angular_step: GLOBAL_STEP,
        });
        let separation = (1.0 / self.coarse).ceil() as i32;
        let rotations: Vec<f64> = hint
            .filter(|_| self.global)
            .map(|h| xy_theta(&h).2)
            .into_iter()
            .chain(self.rotations.iter().copied())
            .collect();
        // Each rotation's search is independent of the others: on the machine's cores, the
        // hits in the rotations' order whatever ran first.
        let mut hits: Vec<_> = crate::parallel::map(&rotations, |&phi| {
            global.best_matches(
                &self.field_coarse,
                &self.search_c,
                &pose(self.a_centre.x, self.a_centre.y, phi),
                &NO_PRIOR,
                self.options.hypotheses_per_rotation,
                separation,
            )
        })
        .into_iter()
        .flatten()
        .collect();
        if let Some(h) = hint {
            hits.extend(matcher(NEAR_WINDOW_M, NEAR_WINDOW_RAD).best_match(
                &self.field_coarse,
                &self.coarse_c,
                &(h * self.to_centre),
                &NO_PRIOR,
            ));
        }
        // A hit whose maps barely overlap cannot pass however well its walls match (a room
        // turned out of the other map's view, its one wall on the other's): such hits go last,
        // or their slides along the wall fill every place.
        let mut ranked: Vec<(bool, f64, Pose2, f64)> = crate::parallel::map(&hits, |hit| {
            let e = self
                .coarse_verifier
                .evidence(&(hit.pose * self.from_centre));
            let overlaps = e.overlap_m2() >= self.options.min_overlap_m2;
            (overlaps, e.net_wall_m(), hit.pose, hit.score)
        });
        ranked.sort_by(|x, y| y.0.cmp(&x.0).then(y.1.total_cmp(&x.1)));
        keep_best_fit(&mut ranked, self.options.refined);
        ranked
            .into_iter()
            .take(self.options.refined)
            .map(|(_, _, p, fit)| (p, fit))
            .collect()
    }

    /// The hypothesis refined from `start`: a local search on the coarse field, wide in angle (the
    /// spectra's peaks can be a few degrees off the rotation of a small overlap), then
    /// [`Self::settled`] from its optimum. That optimum can also lie a few degrees from a right
    /// start (hollow double walls in a small overlap); when it moved that far and does not pass,
    /// the start itself is settled too, and the better kept. A pass that needed walls beside
    /// walls counted as agreeing is no pass here: a pose 2° off a right start leaves every wall
    /// a cell from its copy, which that count forgives (the synthetic harness's hospital, seed
    /// 11: 2.4° off, where the start passed rigidly).
    fn refine(&self, start: &Pose2) -> Hypothesis {
        let widened = matcher(2.0 * self.coarse, COARSE_LOCAL_BINS * BIN)
            .best_match(&self.field_coarse, &self.search_c, start, &NO_PRIOR)
            .map_or(*start, |m| m.pose);
        let h = self.settled(&widened);
        let (x0, y0, t0) = xy_theta(start);
        let (x1, y1, t1) = xy_theta(&widened);
        let moved = angle_distance(t0, t1) > FAR_TURN_BINS * BIN
            || (x1 - x0).hypot(y1 - y0) > FAR_SHIFT_CELLS * self.coarse;
        if (h.valid && !h.beside_walls) || !moved {
            return h;
        }
        let unmoved = self.settled(start);
        let better = if h.valid {
            unmoved.supersedes(&h)
        } else {
            (unmoved.valid, unmoved.score) > (h.valid, h.score)
        };
        if better { unmoved } else { h }
    }

    /// The hypothesis settled from `start`: a narrow search on the fine field, Gauss–Newton
    /// there, and, unless the evidence already rules it out, Gauss–Newton on the finer input's
    /// cells with a narrow kernel (sub-cell, sub-degree).
    fn settled(&self, start: &Pose2) -> Hypothesis {
        let lattice = matcher(2.0 * self.coarse, BIN)
            .best_match(self.field_fine, &self.fine_c, start, &NO_PRIOR)
            .map_or(*start, |m| m.pose);
        let basin = self.refiner.refine(self.field_fine, &self.fine_c, &lattice);
        let h = self.judged(&basin);
        // Most aliases score nothing; the precise pass is for the others, and for one whose walls
        // agree but that the fine field's wider kernel held a degree or two off (its
        // contradictions cancel its score there; hollow double walls do this).
        let o = self.options;
        let agrees = h.acceptance >= o.min_acceptance
            && h.wall_match >= o.min_wall_match
            && h.matched_wall_m >= o.min_matched_wall_m;
        if h.score > 0.0 || agrees {
            self.precise(&basin)
        } else {
            h
        }
    }

    /// The accepted hypothesis once more on the finer input's cells, from a search a few degrees
    /// wide: the wider kernel of the fine pass can leave it a degree or two from the narrow
    /// kernel's optimum, outside Gauss–Newton's reach (twice-coarser views of a small overlap).
    fn polish(&self, h: &Hypothesis) -> Hypothesis {
        let start = h.transform * self.to_centre;
        let on_lattice = matcher(2.0 * self.fine, NATIVE_LOCAL_BINS * BIN)
            .best_match(&self.field_native, &self.native_search_c, &start, &NO_PRIOR)
            .map_or(start, |m| m.pose);
        self.precise(&on_lattice)
    }

    /// Gauss–Newton from `start` (a pose of B's centre frame) on the finer input's cells with the
    /// narrow kernel, judged.
    fn precise(&self, start: &Pose2) -> Hypothesis {
        self.judged(
            &self
                .refiner
                .refine(&self.field_native, &self.native_c, start),
        )
    }

    /// The verification figures of `at` (a pose of B's centre frame) and its fit on the finest
    /// field.
    fn judged(&self, at: &Pose2) -> Hypothesis {
        let mut h = verify(&self.verifier, &(at * self.from_centre), self.options);
        h.fit = GaussNewtonRefiner::score(&self.field_native, &self.native_c, at);
        h
    }
}

/// Gives the overlapping hit that the coarse field scored best (`.3`) the last of the first
/// `keep` places of `ranked` (hits ranked by whether they overlap, `.0`, then by their rigid
/// coarse evidence), unless it already holds one. The rigid evidence charges a drifted map's
/// right transform ten times over for each wall a cell or two off, while slides of long
/// straight walls that barely overlap are charged nothing: one kind of evidence must not swamp
/// the other.
fn keep_best_fit<T>(ranked: &mut [(bool, f64, T, f64)], keep: usize) {
    let best_fit = ranked
        .iter()
        .enumerate()
        .filter(|(_, r)| r.0)
        .max_by(|x, y| x.1.3.total_cmp(&y.1.3))
        .map(|(i, _)| i);
    if let Some(i) = best_fit
        && i >= keep
        && keep > 0
    {
        ranked.swap(keep - 1, i);
    }
}

/// The verification figures of the evidence for `transform`.
fn verify(verifier: &Verifier, transform: &Pose2, options: &AlignOptions) -> Hypothesis {
    let rigid = verifier.evidence(transform);
    let constraint_m = verifier.constraint_m(transform);
    let passes = |e: &super::verify::Evidence, acceptance: f64, min_score_m: f64| {
        let score = e.net_wall_m().max(0.0);
        let valid = acceptance >= options.min_acceptance
            && e.wall_match() >= options.min_wall_match
            && e.overlap_m2() >= options.min_overlap_m2
            && e.matched_wall_m() >= options.min_matched_wall_m
            && score >= min_score_m
            && constraint_m >= options.min_constraint_m;
        (valid, score)
    };
    let (rigid_valid, rigid_score) =
        passes(&rigid, rigid.agreement.acceptance(), options.min_score_m);
    // The tolerant count is paid for only where a verdict may read it: a hypothesis that passes
    // rigidly makes the verdict rigid, and one whose cells disagree wholesale is no drift.
    // Elsewhere the tolerant figures are the rigid ones.
    let hopeless = rigid.agreement.acceptance() < TOLERANT_MIN_ACCEPTANCE
        || rigid.wall_match() < TOLERANT_MIN_WALL_MATCH;
    let tolerant = (!rigid_valid && !hopeless && options.drift != DriftTolerance::RIGID)
        .then(|| verifier.drift_tolerant_from(rigid, transform));
    let e = tolerant.unwrap_or(rigid);
    let mut acceptance = e.agreement.acceptance();
    let (mut regional, mut beside_walls) = (false, false);
    let (valid, score) = match tolerant {
        None => (rigid_valid, rigid_score),
        // The tolerance is freedom to explain disagreement away: a verdict that rests on it
        // must rest on more shared wall.
        Some(t) => {
            let whole = passes(&t, acceptance, TOLERANT_SCORE_FACTOR * options.min_score_m);
            let more_wall = REGIONAL_SCORE_FACTOR * options.min_score_m;
            // Contradictions confined to a few tiles (a door open in one run and shut in the
            // other, a corner one SLAM run bent) veto those tiles, not the transform: the rest
            // must then hold even more wall, and the disputed tiles stay a small share.
            let undisputed = |acceptance: f64, min_score_m: f64| {
                (t.disputed_share() <= MAX_DISPUTED_SHARE)
                    .then(|| passes(&t.undisputed(), acceptance, min_score_m))
                    .filter(|(valid, _)| *valid)
            };
            let by_region = || undisputed(acceptance, more_wall);
            // Two runs draw one wall a cell apart, or one draws it thicker, and each such cell
            // disagrees with the other map's free space as much as a wall in the open would
            // (real pairs whose walls all match within a cell: acceptance 0.92–0.95). Counted
            // as the walls are, within their tolerance, those cells agree; that is more freedom
            // still, so the verdict asks as much wall as a regional one.
            let relaxed = t.acceptance_beside_walls();
            let by_walls_beside =
                || Some(passes(&t, relaxed, more_wall)).filter(|(valid, _)| *valid);
            // A drifted corner and walls drawn a cell apart elsewhere, in one pair (a real pair
            // of seattle: disputed share 0.16, acceptance 0.937 exactly and 0.97 beside walls):
            // both freedoms at once, and one factor of the least score more than either asks.
            let by_both = || undisputed(relaxed, BOTH_SCORE_FACTOR * options.min_score_m);
            if whole.0 {
                whole
            } else if let Some(passed) = by_region() {
                regional = true;
                passed
            } else if let Some(passed) = by_walls_beside() {
                (beside_walls, acceptance) = (true, relaxed);
                passed
            } else if let Some(passed) = by_both() {
                (regional, beside_walls, acceptance) = (true, true, relaxed);
                passed
            } else {
                whole
            }
        }
    };
    let (matched_wall_m, contradicting_wall_m) = (e.matched_wall_m(), e.contradicting_wall_m());
    let wall_match = e.wall_match();
    let overlap_m2 = e.overlap_m2();
    let (x, y, theta) = xy_theta(transform);
    Hypothesis {
        transform: *transform,
        x,
        y,
        theta: normalize_angle(theta),
        acceptance,
        overlap_cells: e.agreement.overlap(),
        overlap_m2,
        wall_match,
        matched_wall_m,
        contradicting_wall_m,
        constraint_m,
        score,
        valid,
        rigid_score,
        rigid_valid,
        disputed_share: tolerant.map_or(0.0, |t| t.disputed_share()),
        regional,
        beside_walls,
        fit: 0.0,
        search_fit: 0.0,
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_hit_the_coarse_field_liked_best_is_refined_whatever_its_rigid_evidence() {
        // (overlaps, rigid net wall, name, coarse-field fit), ranked as `candidates` ranks them.
        let ranked = || {
            vec![
                (true, 21.0, "slide 1", 0.2),
                (true, 20.0, "slide 2", 0.2),
                (true, 19.0, "slide 3", 0.1),
                (true, -20.0, "drifted right transform", 0.6),
                (false, 30.0, "no overlap", 0.9),
            ]
        };
        let names = |r: &[(bool, f64, &'static str, f64)], keep: usize| -> Vec<&'static str> {
            r.iter().take(keep).map(|h| h.2).collect()
        };
        let mut r = ranked();
        keep_best_fit(&mut r, 2);
        assert_eq!(names(&r, 2), ["slide 1", "drifted right transform"]);
        // Already kept: nothing moves; a hit that does not overlap never takes a place.
        let mut r = ranked();
        keep_best_fit(&mut r, 4);
        assert_eq!(names(&r, 5), names(&ranked(), 5));
        let mut r: Vec<_> = ranked().into_iter().filter(|h| !h.0 || h.3 < 0.5).collect();
        keep_best_fit(&mut r, 2);
        assert_eq!(names(&r, 2), ["slide 1", "slide 2"]);
    }
    use rand::{RngExt, SeedableRng};

    #[test]
    fn an_axis_aligned_map_at_whole_multiples_of_its_cells_resamples_as_the_general_rule_does() {
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(11);
        for case in 0..12 {
            let (w, h) = (rng.random_range(5..60), rng.random_range(5..60));
            let g = GridGeometry::new(0.05, pose(-1.3, 0.7 * case as f64, 0.0), w, h).unwrap();
            let states: Vec<CellState> = (0..g.len())
                .map(|_| {
                    [CellState::Unknown, CellState::Free, CellState::Occupied]
                        [rng.random_range(0..3)]
                })
                .collect();
            let grid = OccupancyGrid::from_states(g, &states);
            for k in [1.0, 2.0, 3.0, 5.0] {
                let fast = axis_aligned(&grid, 0.05 * k);
                let general = PlacedGrid::unmoved(&grid).states_on(fast.geometry());
                assert_eq!(fast.states(), general, "case {case}, {k}× the cells");
            }
        }
    }

    #[test]
    fn wall_points_are_each_coarse_cell_with_a_wall_once_in_the_order_first_reached() {
        use rand::{RngExt, SeedableRng};
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(5);
        for case in 0..12 {
            let yaw = [0.0, 0.4, -2.0][case % 3];
            let g = GridGeometry::new(0.05, pose(-3.1, 1.7, yaw), 61, 47).unwrap();
            let states: Vec<CellState> = (0..g.len())
                .map(|_| {
                    if rng.random_range(0..10) == 0 {
                        CellState::Occupied
                    } else {
                        CellState::Free
                    }
                })
                .collect();
            let grid = OccupancyGrid::from_states(g, &states);
            let resolution = [0.05, 0.125, 0.3, 0.1][case % 4];
            let mut seen = std::collections::HashSet::new();
            let mut want = Vec::new();
            for (i, s) in states.iter().enumerate() {
                if *s != CellState::Occupied {
                    continue;
                }
                let (c, r) = g.col_row(i);
                let p = g.cell_center(c, r);
                let key = (
                    (p.x / resolution).floor() as i64,
                    (p.y / resolution).floor() as i64,
                );
                if seen.insert(key) {
                    want.push(Point2::new(
                        (key.0 as f64 + 0.5) * resolution,
                        (key.1 as f64 + 0.5) * resolution,
                    ));
                }
            }
            assert!(!want.is_empty());
            assert_eq!(wall_points(&grid, resolution), want, "case {case}");
        }
    }

    #[test]
    fn within_a_basin_the_fit_decides_unless_the_walls_agree_far_better_elsewhere() {
        let at = |score: f64, fit: f64, valid: bool| Hypothesis {
            transform: Pose2::identity(),
            x: 0.0,
            y: 0.0,
            theta: 0.0,
            acceptance: 0.97,
            overlap_cells: 1000,
            overlap_m2: 10.0,
            wall_match: 0.95,
            matched_wall_m: score,
            contradicting_wall_m: 0.0,
            constraint_m: 5.0,
            score,
            valid,
            rigid_score: 0.0,
            rigid_valid: false,
            disputed_share: 0.0,
            regional: false,
            beside_walls: false,
            fit,
            search_fit: 0.0,
        };
        // Scores alike: the better fit stands, either way round.
        assert!(at(30.0, 0.30, true).supersedes(&at(40.0, 0.25, true)));
        assert!(!at(40.0, 0.25, true).supersedes(&at(30.0, 0.30, true)));
        // Four times the net wall: the walls' pose stands whatever the fits.
        assert!(at(157.0, 0.23, true).supersedes(&at(39.0, 0.32, true)));
        assert!(!at(39.0, 0.32, true).supersedes(&at(157.0, 0.23, true)));
        // A refused pose wins nothing by its score; two without walls compare by fit.
        assert!(!at(157.0, 0.23, false).supersedes(&at(39.0, 0.32, true)));
        assert!(at(0.0, 0.2, false).supersedes(&at(0.0, 0.1, false)));
    }

    #[test]
    fn within_a_basin_a_pose_whose_walls_pass_whole_stands_over_one_that_passes_by_region() {
        // Figures of the real-map benchmark's seed 1, fhw pieces 1 and 3: the polish moved the
        // right pose (0.6 m contradicting) 0.6° to one that passes only once its disputed tiles
        // (23.8 m contradicting) are set aside, for a fit better by a thousandth.
        let whole = Hypothesis {
            transform: Pose2::identity(),
            x: 0.0,
            y: 0.0,
            theta: 0.0,
            acceptance: 0.980,
            overlap_cells: 23531,
            overlap_m2: 235.3,
            wall_match: 0.998,
            matched_wall_m: 184.3,
            contradicting_wall_m: 0.6,
            constraint_m: 60.5,
            score: 178.3,
            valid: true,
            rigid_score: 0.0,
            rigid_valid: false,
            disputed_share: 0.013,
            regional: false,
            beside_walls: false,
            fit: 0.2955,
            search_fit: 0.0,
        };
        let by_region = Hypothesis {
            acceptance: 0.967,
            wall_match: 0.928,
            matched_wall_m: 153.2,
            contradicting_wall_m: 23.8,
            score: 148.3,
            disputed_share: 0.102,
            regional: true,
            fit: 0.2959,
            ..whole
        };
        assert!(whole.supersedes(&by_region));
        assert!(!by_region.supersedes(&whole));
        // A regional score twice the whole one does not change that, nor does a better fit.
        let twice = Hypothesis {
            score: 2.5 * whole.score,
            fit: 0.33,
            ..by_region
        };
        assert!(whole.supersedes(&twice));
        // Nor does a pose that passes only with walls beside walls counted as agreeing.
        let beside = Hypothesis {
            regional: false,
            beside_walls: true,
            fit: 0.33,
            ..by_region
        };
        assert!(whole.supersedes(&beside));
        assert!(!beside.supersedes(&whole));
        // A refused pose gains nothing from being whole.
        let refused = Hypothesis {
            valid: false,
            ..whole
        };
        assert!(by_region.supersedes(&refused));
        // Both regional: the fit decides, as between any two alike.
        let regional_better_fit = Hypothesis {
            fit: 0.31,
            ..by_region
        };
        assert!(regional_better_fit.supersedes(&by_region));
    }

    #[test]
    fn within_a_basin_a_pose_that_passes_rigidly_stands_over_one_only_the_tolerance_passes() {
        // Figures of the real-map benchmark's seed 7, acapulco pieces 0 and 1: the right pose
        // passes rigidly with 66 m (its tolerant score, never counted, would be higher); 0.3 m
        // off, a pose passes only under the tolerance, with 197 m.
        let rigid = Hypothesis {
            transform: Pose2::identity(),
            x: 0.0,
            y: 0.0,
            theta: 0.0,
            acceptance: 0.989,
            overlap_cells: 88489,
            overlap_m2: 884.9,
            wall_match: 0.96,
            matched_wall_m: 328.6,
            contradicting_wall_m: 26.3,
            constraint_m: 148.6,
            score: 65.6,
            valid: true,
            rigid_score: 65.6,
            rigid_valid: true,
            disputed_share: 0.0,
            regional: false,
            beside_walls: false,
            fit: 0.47,
            search_fit: 0.0,
        };
        let tolerant = Hypothesis {
            matched_wall_m: 235.0,
            contradicting_wall_m: 3.8,
            score: 197.0,
            rigid_score: 0.0,
            rigid_valid: false,
            fit: 0.27,
            ..rigid
        };
        assert!(rigid.supersedes(&tolerant));
        assert!(!tolerant.supersedes(&rigid));
        // Whatever the fits.
        let worse_fit = Hypothesis { fit: 0.2, ..rigid };
        assert!(worse_fit.supersedes(&tolerant));
        // Both passing rigidly: their rigid scores and fits compare as before.
        let other_rigid = Hypothesis {
            score: 160.0,
            rigid_score: 160.0,
            fit: 0.3,
            ..rigid
        };
        assert!(other_rigid.supersedes(&rigid));
    }
}
