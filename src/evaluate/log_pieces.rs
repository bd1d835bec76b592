//! The real-map benchmark: partial maps made the way different robots make them, each by its own
//! SLAM run, from real laser logs.
//!
//! Each CARMEN log is cut into 3 or 4 contiguous pieces of 25–45 % of its scans, as 3 or 4
//! robots would have driven the building. Each piece starts its odometry at (0, 0, 0), as a robot
//! does when it is switched on, gets its own perturbation of the odometry (the motion model, its
//! own seed) and is mapped by the project's SLAM at 0.05 m or 0.1 m, in its own frame. So two
//! pieces' maps disagree the way two robots' maps do: drift, doubled walls, people and doors.
//!
//! The truth between two piece maps comes from the log's corrected poses. Each map's frame is
//! placed in the log's frame by a least-squares fit of its SLAM trajectory to the corrected poses
//! (rotation and translation, no scale), over the scans near the area the two pieces share (a
//! SLAM map bends a little, so a fit over the whole trajectory can be off where the maps meet);
//! then the truth is refined on the two maps' walls by the harness's own ICP
//! ([`super::wall_icp`], nothing of the merge engine's, so that the truth does not lean towards
//! the answer of the method it judges), and how far that moved it is reported. A
//! piece whose SLAM broke (its trajectory does not fit the corrected poses) makes its cases
//! `broken`: reported apart, not counted as the merger's failure.
//!
//! Pairs of pieces of different logs are pairs of different buildings: they must be refused.

use crate::error::{Error, Result};
use crate::grid::resample::PlacedGrid;
use crate::grid::{CellState, OccupancyGrid};
use crate::merge::align::{AlignOptions, AlignStatus, Hypothesis, align, axis_aligned, refine_at};
use crate::merge::evaluation::{
    NEAR_MISS_CELLS, NEAR_MISS_DEG, Outcome, SUCCESS_CELLS, SUCCESS_DEG,
};
use crate::pose::{Pose2, angle_distance, pose, xy_theta};
use crate::replay::{Recording, perturb, read_recording};
use crate::scenario::OdometryNoise;
use crate::slam::{GridSlam, SlamOptions};
use nalgebra::Point2;
use rand::{RngExt, SeedableRng};
use rand_chacha::ChaCha8Rng;
use serde::Serialize;
use std::path::{Path, PathBuf};
use std::time::Instant;

/// How the benchmark is made.
#[derive(Debug, Clone)]
pub struct LogBenchmarkOptions {
    /// Seed of the cuts, the perturbations and the cell sizes.
    pub seed: u64,
    /// Odometry noise given to every piece (the motion model's α1…α4).
    pub odom_noise: OdometryNoise,
    /// Pairs of different buildings per log.
    pub different_per_log: usize,
    /// The merge engine's settings.
    pub align: AlignOptions,
}

/// The odometry noise of the benchmark unless told: a quarter of the motion model's usual
/// (0.05, 0.01, 0.05, 0.01), a good wheel encoder.
pub const DEFAULT_NOISE: OdometryNoise = OdometryNoise {
    alpha1: 0.0125,
    alpha2: 0.0025,
    alpha3: 0.0125,
    alpha4: 0.0025,
};

/// One piece of a log, mapped by its own SLAM run.
#[derive(Debug, Clone)]
pub struct PieceMap {
    /// The log's name (its file name without `-corrected.log.gz`).
    pub building: String,
    /// Which piece of the log (0…).
    pub index: usize,
    /// First and one-past-last scan of the log.
    pub scans: (usize, usize),
    /// The map, in the piece's own frame (its first odometry reading).
    pub map: OccupancyGrid,
    /// The SLAM pose of every scan, in the map's frame.
    pub trajectory: Vec<Pose2>,
    /// The log's corrected pose of every scan, in the log's frame.
    pub reference: Vec<Pose2>,
    /// The pose of the map's frame in the log's frame, fitted over the whole trajectory.
    pub frame_in_log: Pose2,
    /// RMS distance (m) between the fitted trajectory and the corrected poses.
    pub fit_residual_m: f64,
}

impl PieceMap {
    /// The piece's name in reports, e.g. `intel/2`.
    pub fn name(&self) -> String {
        format!("{}/{}", self.building, self.index)
    }
}

/// The rigid transform (pose) that best carries `from` onto `to` in the least-squares sense
/// (Umeyama without scale), and the RMS distance left. `None` for fewer than two points.
pub fn fit_rigid(from: &[Point2<f64>], to: &[Point2<f64>]) -> Option<(Pose2, f64)> {
    assert_eq!(from.len(), to.len(), "one target per point");
    let headless = |p: &Point2<f64>| pose(p.x, p.y, 0.0);
    let (from, to): (Vec<Pose2>, Vec<Pose2>) = (
        from.iter().map(headless).collect(),
        to.iter().map(headless).collect(),
    );
    fit_poses(&from, &to, 0.0)
}

/// The rigid transform that best carries the poses `from` onto `to`: their positions in the
/// least-squares sense, and their headings too, a radian weighing as `heading_scale_m` metres
/// (the headings' unit vectors, scaled, join the centred positions in Umeyama's sums, so the
/// rotation stays closed-form). Headings pin the rotation down where the positions cannot: a
/// short or straight stretch of trajectory. Returns the RMS distance left between positions.
pub fn fit_poses(from: &[Pose2], to: &[Pose2], heading_scale_m: f64) -> Option<(Pose2, f64)> {
    assert_eq!(from.len(), to.len(), "one target per pose");
    if from.len() < 2 {
        return None;
    }
    let n = from.len() as f64;
    let mean = |p: &[Pose2]| {
        p.iter()
            .fold(nalgebra::Vector2::zeros(), |s, q| s + q.translation.vector)
            / n
    };
    let (mf, mt) = (mean(from), mean(to));
    let (mut dot, mut cross) = (0.0, 0.0);
    let w = heading_scale_m * heading_scale_m;
    for (f, t) in from.iter().zip(to) {
        let (a, b) = (f.translation.vector - mf, t.translation.vector - mt);
        dot += a.x * b.x + a.y * b.y;
        cross += a.x * b.y - a.y * b.x;
        let turn = t.rotation.angle() - f.rotation.angle();
        dot += w * turn.cos();
        cross += w * turn.sin();
    }
    let theta = cross.atan2(dot);
    let rotation = nalgebra::Rotation2::new(theta);
    let t = mt - rotation * mf;
    let fitted = pose(t.x, t.y, theta);
    Some((fitted, placed_rms(&fitted, from.iter().zip(to))))
}

/// RMS distance (m) between the positions of each pair's first pose, placed by `placement`, and
/// of its second.
fn placed_rms<'a>(placement: &Pose2, pairs: impl Iterator<Item = (&'a Pose2, &'a Pose2)>) -> f64 {
    let (sum, n) = pairs.fold((0.0, 0usize), |(sum, n), (f, t)| {
        let placed = placement * Point2::from(f.translation.vector);
        (
            sum + (placed - Point2::from(t.translation.vector)).norm_squared(),
            n + 1,
        )
    });
    (sum / n.max(1) as f64).sqrt()
}

/// How much a reference's headings weigh in a frame fit (a radian as this many metres), by where
/// the reference comes from.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum ReferenceHeadings {
    /// A log's corrected poses: positions only. Weighing their headings as 1 m per radian moved
    /// three truths of held-out seeds 5-8 by 0.4-0.6°, one towards the merge the walls find and
    /// two away from it, so the walls do not side with them.
    Estimated,
    /// The simulator's true poses: exact headings, which pin the rotation down where a short or
    /// straight stretch of trajectory cannot.
    Exact,
}

impl ReferenceHeadings {
    fn scale_m(self) -> f64 {
        match self {
            Self::Estimated => 0.0,
            Self::Exact => 1.0,
        }
    }
}

/// The scans a frame fit over `subset` of `n` scans uses: the subset, or all of them when it
/// is `None` or holds too few to fit on.
fn fitted_scans(subset: Option<&[usize]>, n: usize) -> Vec<usize> {
    match subset {
        Some(s) if s.len() >= 5 => s.to_vec(),
        _ => (0..n).collect(),
    }
}

/// The frame fit of `estimate` (map frame) to `reference` (log frame) over the scans `subset`
/// (all of them when `None`).
pub(crate) fn fit_frame(
    estimate: &[Pose2],
    reference: &[Pose2],
    headings: ReferenceHeadings,
    subset: Option<&[usize]>,
) -> (Pose2, f64) {
    let picked = fitted_scans(subset, estimate.len());
    let from: Vec<Pose2> = picked.iter().map(|&i| estimate[i]).collect();
    let to: Vec<Pose2> = picked.iter().map(|&i| reference[i]).collect();
    fit_poses(&from, &to, headings.scale_m()).unwrap_or((Pose2::identity(), 0.0))
}

/// The cuts of a log of `n` scans: 3 or 4 contiguous pieces of 25–45 % of the scans each,
/// spread from its start to its end (consecutive pieces overlap in time only when their lengths
/// add up to more than the log).
pub fn cuts(n: usize, rng: &mut ChaCha8Rng) -> Vec<(usize, usize)> {
    let k = if rng.random_bool(0.5) { 3 } else { 4 };
    let lengths: Vec<usize> = (0..k)
        .map(|_| ((rng.random_range(0.25..0.45) * n as f64).round() as usize).max(2))
        .collect();
    let total: usize = lengths.iter().sum();
    let gap = (n as f64 - total as f64) / (k - 1) as f64;
    let mut start = 0.0f64;
    lengths
        .iter()
        .map(|&len| {
            let s = (start.round().max(0.0) as usize).min(n.saturating_sub(len));
            start += len as f64 + gap;
            (s, (s + len).min(n))
        })
        .collect()
}

/// The pieces of one log: cut, each re-based to start at the identity, perturbed and mapped.
pub fn pieces_of(
    building: &str,
    recording: &Recording,
    options: &LogBenchmarkOptions,
    rng: &mut ChaCha8Rng,
) -> Vec<PieceMap> {
    let reference: Vec<Pose2> = recording.scans.iter().map(|s| s.1).collect();
    // The draws first, in order; then the pieces' SLAM runs, in parallel.
    let specs: Vec<(usize, (usize, usize), f64, u64)> = cuts(recording.scans.len(), rng)
        .into_iter()
        .enumerate()
        .map(|(index, cut)| {
            let resolution = if rng.random_bool(0.6) { 0.05 } else { 0.1 };
            (index, cut, resolution, rng.random::<u64>())
        })
        .collect();
    crate::parallel::map(&specs, |&(index, (s, e), resolution, noise_seed)| {
        let start = reference[s];
        let rebased: Vec<Pose2> = reference[s..e]
            .iter()
            .map(|p| start.inverse() * p)
            .collect();
        let odometry = perturb(&rebased, &options.odom_noise, noise_seed);
        let mut slam = GridSlam::new(
            SlamOptions {
                resolution,
                // The pieces are mapped as the benchmark's figures and tests were measured:
                // by the front end alone. With loop closure (seed 5) 18 of 86 cases merged
                // and 9 were broken, against 20 and 7; worth more seeds before switching.
                loop_closure: None,
                ..SlamOptions::for_logs()
            },
            recording.layout,
        );
        for ((time, _, ranges), odo) in recording.scans[s..e].iter().zip(&odometry) {
            slam.process(*time, odo, ranges, None);
        }
        let trajectory: Vec<Pose2> = slam.trajectory().iter().map(|p| p.pose).collect();
        let piece_reference = reference[s..e].to_vec();
        let (frame_in_log, fit_residual_m) = fit_frame(
            &trajectory,
            &piece_reference,
            ReferenceHeadings::Estimated,
            None,
        );
        PieceMap {
            building: building.to_string(),
            index,
            scans: (s, e),
            map: slam.map().expect("a piece has scans").cropped(1),
            trajectory,
            reference: piece_reference,
            frame_in_log,
            fit_residual_m,
        }
    })
}

/// Scans of `piece` whose corrected pose lies within `reach` metres of one of `other`'s.
fn scans_near(piece: &PieceMap, other: &PieceMap, reach: f64) -> Vec<usize> {
    let reach_sq = reach * reach;
    piece
        .reference
        .iter()
        .enumerate()
        .filter(|(_, p)| {
            other
                .reference
                .iter()
                .any(|q| (p.translation.vector - q.translation.vector).norm_squared() <= reach_sq)
        })
        .map(|(i, _)| i)
        .collect()
}

/// How far (m) the scans of two pieces may be apart and still look at the same walls.
const SHARED_REACH_M: f64 = 4.0;
/// A fit residual (m RMS) above which a piece's SLAM map is taken as broken near the shared area.
pub const BROKEN_LOCAL_RESIDUAL_M: f64 = 0.25;
/// How far the refinement of the truth on the maps' walls may move it and still be trusted.
const TRUSTED_REFINEMENT_DEG: f64 = 1.5;
const TRUSTED_REFINEMENT_M: f64 = 0.3;

/// A pair of piece maps and what is known of it.
#[derive(Debug, Clone)]
pub struct RealCase {
    /// Index of the first piece (the reference frame) in the piece list.
    pub a: usize,
    /// Index of the second.
    pub b: usize,
    /// Pose of B's frame in A's frame; `None` for different buildings.
    pub truth: Option<Pose2>,
    /// Share of the smaller map's known area that the other also knows, under the truth.
    pub overlap: f64,
    /// RMS fit residual (m) of each piece over the scans near the shared area.
    pub local_residual_m: (f64, f64),
    /// How far refining the fitted truth on the maps' walls moved it (degrees, m at B's centre);
    /// `None` when no refinement stayed within 1.5° and 0.3 m of the fit (the fit is the truth).
    pub refinement: Option<(f64, f64)>,
    /// A piece's SLAM broke near the shared area: not the merger's case.
    pub broken: bool,
    /// What the corrected poses can say of any transform between the two maps; `None` where
    /// they are not at hand (different buildings, saved cases, whose pieces keep no trajectory).
    pub reference: Option<ReferenceCheck>,
}

/// A's frame in the log's frame, fitted over A's scans near B, and B's scans near A: with them,
/// any transform between the two maps places B's SLAM poses in the log's frame, to be compared
/// with the corrected ones. A merge beyond the tolerance that the corrected poses fit about as
/// well as the truth lies within what the reference can tell.
#[derive(Debug, Clone)]
pub struct ReferenceCheck {
    a_in_log: Pose2,
    b_near: Vec<usize>,
}

impl ReferenceCheck {
    /// RMS distance (m) between B's SLAM positions near A, placed in the log's frame through
    /// `b_in_a`, and their corrected positions.
    pub fn residual_m(&self, pb: &PieceMap, b_in_a: &Pose2) -> f64 {
        placed_rms(
            &(self.a_in_log * b_in_a),
            self.b_near
                .iter()
                .map(|&i| (&pb.trajectory[i], &pb.reference[i])),
        )
    }
}

/// The known cells' centroid of `map`, in its frame.
pub(crate) fn known_centroid(map: &OccupancyGrid) -> Point2<f64> {
    let g = map.geometry();
    let (mut sum, mut n) = (nalgebra::Vector2::zeros(), 0usize);
    for i in 0..g.len() {
        if map.state(i) != CellState::Unknown {
            let (c, r) = g.col_row(i);
            sum += g.cell_center(c, r).coords;
            n += 1;
        }
    }
    Point2::from(sum / n.max(1) as f64)
}

/// Cell size at which overlaps are measured (m).
const OVERLAP_CELL_M: f64 = 0.1;

/// The share of the smaller map's known area that the other also knows when B's frame has pose
/// `b_in_a` in A's frame.
pub fn known_overlap(a: &OccupancyGrid, b: &OccupancyGrid, b_in_a: &Pose2) -> f64 {
    let a_coarse = axis_aligned(a, OVERLAP_CELL_M);
    let known = |states: &[CellState]| states.iter().filter(|s| **s != CellState::Unknown).count();
    let a_states = a_coarse.states();
    let b_own = known(&axis_aligned(b, OVERLAP_CELL_M).states());
    let b_on_a = PlacedGrid {
        grid: b,
        pose: *b_in_a,
    }
    .states_on(a_coarse.geometry());
    let both = a_states
        .iter()
        .zip(&b_on_a)
        .filter(|(x, y)| **x != CellState::Unknown && **y != CellState::Unknown)
        .count();
    both as f64 / known(&a_states).min(b_own).max(1) as f64
}

/// The errors (degrees, metres at B's known centroid) of `found` against `truth`.
fn errors(found: &Pose2, truth: &Pose2, b_centre: &Point2<f64>) -> (f64, f64) {
    let (_, _, ft) = xy_theta(found);
    let (_, _, tt) = xy_theta(truth);
    (
        angle_distance(ft, tt).to_degrees(),
        (found * b_centre - truth * b_centre).norm(),
    )
}

/// The cases of one log's pieces (`pieces`, all of one building): every pair.
pub fn same_building_cases(
    pieces: &[PieceMap],
    offset: usize,
    headings: ReferenceHeadings,
) -> Vec<RealCase> {
    let mut out = Vec::new();
    for i in 0..pieces.len() {
        for j in i + 1..pieces.len() {
            let (pa, pb) = (&pieces[i], &pieces[j]);
            let near_a = scans_near(pa, pb, SHARED_REACH_M);
            let near_b = scans_near(pb, pa, SHARED_REACH_M);
            let (fa, ra) = fit_frame(&pa.trajectory, &pa.reference, headings, Some(&near_a));
            let (fb, rb) = fit_frame(&pb.trajectory, &pb.reference, headings, Some(&near_b));
            let fitted = fa.inverse() * fb;
            let centre = known_centroid(&pb.map);
            // The fit refined on the maps' walls, by the harness's own ICP rather than the
            // aligner it judges, and kept when it moved no farther than it can be trusted.
            let refined = super::wall_icp::refine_on_walls(&pa.map, &pb.map, &fitted)
                .map(|t| (errors(&t, &fitted, &centre), t))
                .filter(|(moved, _)| {
                    moved.0 <= TRUSTED_REFINEMENT_DEG && moved.1 <= TRUSTED_REFINEMENT_M
                });
            let (truth, refinement) = match refined {
                Some((moved, t)) => (t, Some(moved)),
                None => (fitted, None),
            };
            let res = pa
                .map
                .geometry()
                .resolution()
                .max(pb.map.geometry().resolution());
            out.push(RealCase {
                a: offset + i,
                b: offset + j,
                overlap: known_overlap(&pa.map, &pb.map, &truth),
                truth: Some(truth),
                local_residual_m: (ra, rb),
                refinement,
                broken: ra > BROKEN_LOCAL_RESIDUAL_M.max(2.0 * res)
                    || rb > BROKEN_LOCAL_RESIDUAL_M.max(2.0 * res),
                reference: Some(ReferenceCheck {
                    a_in_log: fa,
                    b_near: fitted_scans(Some(&near_b), pb.trajectory.len()),
                }),
            });
        }
    }
    out
}

/// The overlap bands of the report.
pub const BANDS: [(f64, f64); 4] = [(0.0, 0.1), (0.1, 0.3), (0.3, 0.6), (0.6, 1.01)];
/// The band of pairs of different buildings.
pub const DIFFERENT: &str = "different buildings";

fn band_name(case: &RealCase) -> String {
    match case.truth {
        None => DIFFERENT.into(),
        Some(_) => BANDS
            .iter()
            .find(|(lo, hi)| case.overlap >= *lo && case.overlap < *hi)
            .map_or("other".into(), |(lo, hi)| {
                format!("{:.0}-{:.0}%", lo * 100.0, (hi * 100.0).min(100.0))
            }),
    }
}

/// How one case came out.
#[derive(Debug, Clone, Serialize)]
pub struct RealCaseResult {
    /// The first piece, e.g. `intel/0`.
    pub a: String,
    /// The second piece.
    pub b: String,
    /// The pieces' cell sizes (m).
    pub resolutions: (f64, f64),
    /// Overlap band, or `different buildings`.
    pub band: String,
    /// Share of the smaller map's known area the other knows too, under the truth.
    pub overlap: f64,
    /// A piece's SLAM map broke near the shared area: reported apart.
    pub broken: bool,
    /// The pieces' fit residuals near the shared area (m RMS).
    pub local_residual_m: (f64, f64),
    /// How far refining the truth on the walls moved it (degrees, m), when it was refined.
    pub truth_refinement: Option<(f64, f64)>,
    /// What happened.
    pub outcome: Outcome,
    /// The aligner's verdict.
    pub status: AlignStatus,
    /// Its reason.
    pub reason: String,
    /// Rotation error of a merge (degrees).
    pub rotation_error_deg: Option<f64>,
    /// Translation error of a merge where B's centre lands (m).
    pub translation_error_m: Option<f64>,
    /// That error in cells of the coarser map.
    pub translation_error_cells: Option<f64>,
    /// A wrong merge in the right place: beyond the tolerance, within [`NEAR_MISS_DEG`] and
    /// [`NEAR_MISS_CELLS`] of the truth (imprecise, or a truth the fit could not pin down: not an
    /// alias).
    pub near_miss: bool,
    /// Alignment time (ms).
    pub millis: f64,
    /// The best hypothesis.
    pub best: Option<Hypothesis>,
    /// Rank of the first hypothesis within tolerance of the truth, if any.
    pub truth_rank: Option<usize>,
    /// The truth's own figures: refined from itself and verified (not timed).
    pub truth_fit: Option<Hypothesis>,
    /// The truth (pose of B's frame in A's frame: x, y, θ), if the pieces share a building.
    pub truth: Option<[f64; 3]>,
    /// RMS distance (m) of B's SLAM positions near A from the corrected ones, B placed by the
    /// truth and by the merge ([`ReferenceCheck`]): a merge beyond the tolerance whose figure is
    /// near the truth's is one the reference cannot tell from the truth.
    pub reference_residual_m: Option<ReferenceResiduals>,
}

/// [`RealCaseResult::reference_residual_m`].
#[derive(Debug, Clone, Copy, Serialize)]
pub struct ReferenceResiduals {
    /// B placed by the truth.
    pub truth: f64,
    /// B placed by the merge.
    pub merge: f64,
}

/// Aligns one case and judges it.
pub fn run_case(case: &RealCase, pieces: &[PieceMap], options: &AlignOptions) -> RealCaseResult {
    let (pa, pb) = (&pieces[case.a], &pieces[case.b]);
    let started = Instant::now();
    let alignment = align(&pa.map, &pb.map, options, None);
    let millis = started.elapsed().as_secs_f64() * 1e3;
    let cell = pa
        .map
        .geometry()
        .resolution()
        .max(pb.map.geometry().resolution());
    let centre = known_centroid(&pb.map);
    let judge = |found: &Pose2| case.truth.map(|t| errors(found, &t, &centre));
    let succeeds = |(rot, trans): (f64, f64)| rot <= SUCCESS_DEG && trans <= SUCCESS_CELLS * cell;
    let (outcome, err) = match alignment.transform() {
        Some(found) => match judge(&found) {
            Some(e) if succeeds(e) => (Outcome::Success, Some(e)),
            e => (Outcome::WrongMerge, e),
        },
        None => (Outcome::Refused, None),
    };
    let truth_rank = alignment
        .hypotheses
        .iter()
        .position(|h| judge(&h.transform).is_some_and(succeeds));
    let truth_fit = case
        .truth
        .and_then(|t| refine_at(&pa.map, &pb.map, options, &t));
    RealCaseResult {
        a: pa.name(),
        b: pb.name(),
        resolutions: (
            pa.map.geometry().resolution(),
            pb.map.geometry().resolution(),
        ),
        band: band_name(case),
        overlap: case.overlap,
        broken: case.broken,
        local_residual_m: case.local_residual_m,
        truth_refinement: case.refinement,
        outcome,
        status: alignment.status,
        reason: alignment.reason.clone(),
        rotation_error_deg: err.map(|e| e.0),
        translation_error_m: err.map(|e| e.1),
        translation_error_cells: err.map(|e| e.1 / cell),
        near_miss: outcome == Outcome::WrongMerge
            && err.is_some_and(|(rot, trans)| {
                rot <= NEAR_MISS_DEG && trans <= NEAR_MISS_CELLS * cell
            }),
        millis,
        best: alignment.hypotheses.first().copied(),
        truth_rank,
        truth_fit,
        truth: case.truth.map(|t| {
            let (x, y, th) = xy_theta(&t);
            [x, y, th]
        }),
        reference_residual_m: case
            .reference
            .as_ref()
            .zip(case.truth)
            .zip(alignment.transform())
            .map(|((check, truth), found)| ReferenceResiduals {
                truth: check.residual_m(pb, &truth),
                merge: check.residual_m(pb, &found),
            }),
    }
}

/// The logs of `dir`: every `*.log` and `*.log.gz`, sorted by name.
pub fn logs_in(dir: &Path) -> Result<Vec<PathBuf>> {
    let entries = std::fs::read_dir(dir)
        .map_err(|e| Error::bad_input(dir, format!("cannot read the folder: {e}")))?;
    let mut logs: Vec<PathBuf> = entries
        .filter_map(|e| e.ok().map(|e| e.path()))
        .filter(|p| {
            let name = p.file_name().and_then(|n| n.to_str()).unwrap_or("");
            name.ends_with(".log") || name.ends_with(".log.gz")
        })
        .collect();
    logs.sort();
    if logs.is_empty() {
        return Err(Error::bad_input(
            dir,
            "no CARMEN log (*.log, *.log.gz) in this folder",
        ));
    }
    Ok(logs)
}

/// A log's building name: its file name without `-corrected`, `.gz` and `.log`.
pub fn building_of(log: &Path) -> String {
    let name = log.file_name().and_then(|n| n.to_str()).unwrap_or("log");
    name.trim_end_matches(".gz")
        .trim_end_matches(".log")
        .trim_end_matches("-corrected")
        .to_string()
}

/// The 64-bit FNV-1a hash of `text`: a seed that stays the same across runs and platforms.
pub(crate) fn fnv1a(text: &str) -> u64 {
    text.bytes().fold(0xcbf2_9ce4_8422_2325, |h, b| {
        (h ^ b as u64).wrapping_mul(0x0000_0100_0000_01b3)
    })
}

/// Every piece of every log and every case: the pairs of each building's pieces, and
/// `different_per_log` pairs of pieces of a building and of another.
pub fn build(
    logs: &[PathBuf],
    options: &LogBenchmarkOptions,
) -> Result<(Vec<PieceMap>, Vec<RealCase>)> {
    let buildings = logs
        .iter()
        .map(|log| {
            let recording =
                read_recording(log, None, None, Default::default(), &Default::default())?;
            let building = building_of(log);
            // Seeded by the building's name: another log in the folder changes no log's pieces.
            let mut rng =
                ChaCha8Rng::seed_from_u64(options.seed.wrapping_mul(1_000_003) ^ fnv1a(&building));
            Ok(pieces_of(&building, &recording, options, &mut rng))
        })
        .collect::<Result<Vec<_>>>()?;
    Ok(cases_of_buildings(
        buildings,
        ReferenceHeadings::Estimated,
        options.different_per_log,
        options.seed,
    ))
}

/// The maps of every building (`buildings`, each one's maps) in one list, and the cases: every
/// pair of each building's maps, truths fitted with `headings`, and `different_per_building`
/// pairs of a map of each building and a map of another, drawn with `seed`.
pub fn cases_of_buildings(
    buildings: Vec<Vec<PieceMap>>,
    headings: ReferenceHeadings,
    different_per_building: usize,
    seed: u64,
) -> (Vec<PieceMap>, Vec<RealCase>) {
    let mut pieces: Vec<PieceMap> = Vec::new();
    let mut cases = Vec::new();
    let mut ranges = Vec::new();
    for mine in buildings {
        let offset = pieces.len();
        cases.extend(same_building_cases(&mine, offset, headings));
        ranges.push(offset..offset + mine.len());
        pieces.extend(mine);
    }
    cases.extend(different_building_cases(
        &ranges,
        different_per_building,
        seed,
    ));
    (pieces, cases)
}

/// `per_building` pairs of a map of each building (`ranges`: each building's maps in the piece
/// list) and a map of another, drawn with `seed`.
fn different_building_cases(
    ranges: &[std::ops::Range<usize>],
    per_building: usize,
    seed: u64,
) -> Vec<RealCase> {
    let mut cases = Vec::new();
    let mut rng = ChaCha8Rng::seed_from_u64(seed ^ 0x0d1f_f3e7);
    for (k, own) in ranges.iter().enumerate() {
        for n in 0..per_building {
            let other = &ranges[(k + 1 + n % (ranges.len().max(2) - 1)) % ranges.len()];
            if other == own {
                continue;
            }
            cases.push(RealCase {
                a: rng.random_range(own.clone()),
                b: rng.random_range(other.clone()),
                truth: None,
                overlap: 0.0,
                local_residual_m: (0.0, 0.0),
                refinement: None,
                broken: false,
                reference: None,
            });
        }
    }
    cases
}

/// Counts of one group of cases (a band or a building), broken cases apart.
#[derive(Debug, Clone, Serialize, Default)]
pub struct RealSummary {
    /// The band or the building.
    pub group: String,
    /// Cases whose SLAM maps hold (the merger's cases).
    pub cases: usize,
    /// Merged within the tolerance.
    pub success: usize,
    /// Merged wrong (or merged different buildings).
    pub wrong: usize,
    /// Not merged.
    pub refused: usize,
    /// Of the refusals, those where two distinct transforms passed.
    pub ambiguous: usize,
    /// Success share (for different buildings: refusal share).
    pub rate: f64,
    /// Cases left out because a piece's SLAM map broke near the shared area.
    pub broken: usize,
    /// Median alignment time (ms) over the cases counted.
    pub median_ms: f64,
}

/// Per-group counts of `results`, grouped by `key`.
pub fn summarise_by(
    results: &[RealCaseResult],
    key: impl Fn(&RealCaseResult) -> String,
) -> Vec<RealSummary> {
    let mut keys: Vec<String> = results.iter().map(&key).collect();
    keys.sort();
    keys.dedup();
    keys.into_iter()
        .map(|k| {
            let group: Vec<&RealCaseResult> = results.iter().filter(|r| key(r) == k).collect();
            let counted: Vec<&&RealCaseResult> = group.iter().filter(|r| !r.broken).collect();
            let count = |o: Outcome| counted.iter().filter(|r| r.outcome == o).count();
            let different = counted.iter().all(|r| r.band == DIFFERENT);
            let (success, wrong, refused) = (
                count(Outcome::Success),
                count(Outcome::WrongMerge),
                count(Outcome::Refused),
            );
            let mut times: Vec<f64> = counted.iter().map(|r| r.millis).collect();
            times.sort_by(f64::total_cmp);
            RealSummary {
                group: k,
                cases: counted.len(),
                success,
                wrong,
                refused,
                ambiguous: counted
                    .iter()
                    .filter(|r| r.outcome == Outcome::Refused && r.status == AlignStatus::Ambiguous)
                    .count(),
                rate: if different { refused } else { success } as f64
                    / counted.len().max(1) as f64,
                broken: group.len() - counted.len(),
                median_ms: times.get(times.len() / 2).copied().unwrap_or(0.0),
            }
        })
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    /// B's SLAM poses placed through A's fitted frame and a transform between the maps: zero
    /// residual at the transform the two frames imply, and the offset's size when the
    /// transform is shifted by it.
    #[test]
    fn the_reference_check_measures_a_transform_against_the_corrected_poses() {
        let mut rng = ChaCha8Rng::seed_from_u64(3);
        for _ in 0..10 {
            let mut random_pose = || {
                pose(
                    rng.random_range(-30.0..30.0),
                    rng.random_range(-30.0..30.0),
                    rng.random_range(-3.1..3.1),
                )
            };
            let (a_in_log, b_in_log) = (random_pose(), random_pose());
            let trajectory: Vec<Pose2> = (0..40)
                .map(|k| pose(0.3 * k as f64, (0.2 * k as f64).sin(), 0.05 * k as f64))
                .collect();
            let reference = trajectory.iter().map(|p| b_in_log * p).collect();
            let g = crate::grid::GridGeometry::new(0.1, Pose2::identity(), 4, 4).unwrap();
            let pb = PieceMap {
                building: "b".into(),
                index: 1,
                scans: (0, 40),
                map: OccupancyGrid::from_states(g, &[CellState::Free; 16]),
                trajectory,
                reference,
                frame_in_log: b_in_log,
                fit_residual_m: 0.0,
            };
            let check = ReferenceCheck {
                a_in_log,
                b_near: (10..30).collect(),
            };
            let truth = a_in_log.inverse() * b_in_log;
            assert!(check.residual_m(&pb, &truth) < 1e-9);
            // A shift of 0.2 m in A's frame moves every placed pose by 0.2 m.
            let shifted = pose(0.12, -0.16, 0.0) * truth;
            assert!((check.residual_m(&pb, &shifted) - 0.2).abs() < 1e-9);
        }
    }

    #[test]
    fn the_rigid_fit_recovers_a_known_transform_and_reports_the_noise_left() {
        let mut rng = ChaCha8Rng::seed_from_u64(7);
        for _ in 0..20 {
            let truth = pose(
                rng.random_range(-20.0..20.0),
                rng.random_range(-20.0..20.0),
                rng.random_range(-3.1..3.1),
            );
            let from: Vec<Point2<f64>> = (0..50)
                .map(|_| Point2::new(rng.random_range(-10.0..10.0), rng.random_range(-5.0..5.0)))
                .collect();
            let exact: Vec<Point2<f64>> = from.iter().map(|p| truth * p).collect();
            let (fitted, residual) = fit_rigid(&from, &exact).unwrap();
            let (e_rot, e_at) = errors(&fitted, &truth, &Point2::new(3.0, 1.0));
            assert!(e_rot < 1e-9 && e_at < 1e-9 && residual < 1e-9);
            let noisy: Vec<Point2<f64>> = exact
                .iter()
                .map(|p| {
                    p + nalgebra::Vector2::new(
                        rng.random_range(-0.1..0.1),
                        rng.random_range(-0.1..0.1),
                    )
                })
                .collect();
            let (fitted, residual) = fit_rigid(&from, &noisy).unwrap();
            let (e_rot, e_at) = errors(&fitted, &truth, &Point2::new(3.0, 1.0));
            assert!(e_rot < 0.5 && e_at < 0.05, "{e_rot}° {e_at} m");
            // Uniform on ±0.1 per axis: RMS distance √(2 · 0.01 / 3) ≈ 0.082.
            assert!((0.06..0.1).contains(&residual), "{residual}");
        }
    }

    #[test]
    fn headings_pin_down_the_rotation_of_a_short_straight_fit() {
        let mut rng = ChaCha8Rng::seed_from_u64(11);
        let (mut worst_points, mut worst_poses) = (0.0f64, 0.0f64);
        for _ in 0..20 {
            let truth = pose(
                rng.random_range(-20.0..20.0),
                rng.random_range(-20.0..20.0),
                rng.random_range(-3.1..3.1),
            );
            // Two metres of corridor, driven straight: positions alone leave the rotation to
            // the noise across the corridor.
            let from: Vec<Pose2> = (0..20)
                .map(|k| pose(0.1 * k as f64, 0.0, rng.random_range(-0.01..0.01)))
                .collect();
            let to: Vec<Pose2> = from
                .iter()
                .map(|p| {
                    truth
                        * p
                        * pose(
                            rng.random_range(-0.03..0.03),
                            rng.random_range(-0.03..0.03),
                            rng.random_range(-0.005..0.005),
                        )
                })
                .collect();
            let centre = Point2::new(1.0, 5.0);
            let points = |ps: &[Pose2]| -> Vec<Point2<f64>> {
                ps.iter()
                    .map(|p| Point2::from(p.translation.vector))
                    .collect()
            };
            let (by_points, _) = fit_rigid(&points(&from), &points(&to)).unwrap();
            let (by_poses, residual) =
                fit_poses(&from, &to, ReferenceHeadings::Exact.scale_m()).unwrap();
            worst_points = worst_points.max(errors(&by_points, &truth, &centre).0);
            worst_poses = worst_poses.max(errors(&by_poses, &truth, &centre).0);
            assert!(residual < 0.06, "{residual}");
        }
        assert!(worst_poses < 0.5, "with headings: up to {worst_poses:.2}°");
        assert!(
            worst_points > 2.0 * worst_poses,
            "positions alone: up to {worst_points:.2}°, with headings {worst_poses:.2}°"
        );
    }

    #[test]
    fn the_cuts_are_contiguous_pieces_of_a_quarter_to_near_half_of_the_log() {
        for seed in 0..50 {
            let mut rng = ChaCha8Rng::seed_from_u64(seed);
            let n = 900;
            let pieces = cuts(n, &mut rng);
            assert!((3..=4).contains(&pieces.len()));
            assert_eq!(pieces[0].0, 0);
            assert_eq!(pieces.last().unwrap().1, n);
            for (s, e) in &pieces {
                let share = (e - s) as f64 / n as f64;
                assert!((0.249..=0.451).contains(&share), "{share}");
            }
            assert!(pieces.windows(2).all(|w| w[0].0 < w[1].0));
        }
    }
}
