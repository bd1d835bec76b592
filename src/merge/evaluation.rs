//! The merge evaluation harness: pairs of partial views cut out of maps with a known answer, the
//! aligner run on each, and success, wrong merges, refusals and time counted per overlap band.
//!
//! A view is a rectangle of the source map seen in its own frame (any rotation over the full
//! circle, any position), at the view's cell size: cells are looked up in the source with the max
//! rule; walls are kept only where they face free space (what a lidar sees), and seeded noise drops
//! some wall cells and some free cells (unexplored patches). The overlap of a pair is the share of
//! the second view's area that lies inside the first. Pairs of different places take their views
//! from two different maps, or from two disjoint parts of one map; they must be refused.

use super::align::{AlignOptions, AlignStatus, Hypothesis, align, align_near, refine_at};
use crate::grid::resample::PlacedGrid;
use crate::grid::{CellState, GridGeometry, OccupancyGrid};
use crate::pose::{Pose2, angle_distance, pose, xy_theta};
use rand::{RngExt, SeedableRng};
use rand_chacha::ChaCha8Rng;
use serde::Serialize;
use std::time::Instant;

/// A map views are cut from.
#[derive(Debug, Clone)]
pub struct Source {
    /// Its name in the report.
    pub name: String,
    /// The whole map (every cell known: walls occupied, the rest free, unknown where the source
    /// itself is unknown).
    pub map: OccupancyGrid,
    /// Cell size of the views cut from it (m).
    pub view_resolution: f64,
    /// Side of a view (m, before rotation).
    pub view_size: (f64, f64),
}

/// A pair with its answer.
#[derive(Debug, Clone)]
pub struct Case {
    /// First view (the reference frame).
    pub a: OccupancyGrid,
    /// Second view.
    pub b: OccupancyGrid,
    /// Pose of B's frame in A's frame; `None` for different places.
    pub truth: Option<Pose2>,
    /// Share of B's rectangle inside A's.
    pub overlap: f64,
    /// Where the views come from.
    pub label: String,
}

/// How a case came out.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
#[serde(rename_all = "snake_case")]
pub enum Outcome {
    /// Merged within [`SUCCESS_DEG`] and [`SUCCESS_CELLS`] of the answer.
    Success,
    /// Merged, but wrong (or merged a pair of different places).
    WrongMerge,
    /// Not merged.
    Refused,
}

/// One case's line in the report.
#[derive(Debug, Clone, Serialize)]
pub struct CaseResult {
    /// Where the views come from.
    pub label: String,
    /// Overlap band, e.g. `40-60%`, or `different places`.
    pub band: String,
    /// Second view's cell size over the first's.
    pub scale: f64,
    /// What happened.
    pub outcome: Outcome,
    /// The aligner's verdict (a refusal is `ambiguous` when two distinct transforms passed).
    pub status: AlignStatus,
    /// Rotation error (degrees) of a merge.
    pub rotation_error_deg: Option<f64>,
    /// Translation error (cells of the coarser view) of a merge.
    pub translation_error_cells: Option<f64>,
    /// Alignment time (ms).
    pub millis: f64,
    /// The figures of the best hypothesis.
    pub best: Option<super::align::Hypothesis>,
    /// Rank of the first hypothesis within tolerance of the answer, if any was found.
    pub truth_rank: Option<usize>,
    /// The figures of that hypothesis.
    pub truth_hypothesis: Option<super::align::Hypothesis>,
    /// The figures of the second hypothesis.
    pub second: Option<super::align::Hypothesis>,
    /// The truth's own figures: the answer refined (from itself, and by a search around it) and
    /// verified as the aligner would (not timed).
    pub truth_fit: Option<Hypothesis>,
    /// A valid hypothesis far from the answer fits the maps at least as well as the answer does
    /// (scores at least the truth's): no method that reads only the two maps can prefer the
    /// answer, and refusing is the right outcome.
    pub indistinguishable: bool,
    /// A wrong merge in the right place: beyond the tolerance, but within [`NEAR_MISS_DEG`] and
    /// [`NEAR_MISS_CELLS`] of the answer (an imprecise merge, not an alias).
    pub near_miss: bool,
}

/// Rotation error (degrees) within which a merge is a success.
pub const SUCCESS_DEG: f64 = 1.0;
/// Translation error (cells of the coarser view) within which a merge is a success.
pub const SUCCESS_CELLS: f64 = 3.0;
/// Rotation error (degrees) within which a wrong merge counts as in the right place.
pub const NEAR_MISS_DEG: f64 = 5.0;
/// Translation error (cells of the coarser view) within which a wrong merge counts as in the
/// right place.
pub const NEAR_MISS_CELLS: f64 = 10.0;

/// Counts per band.
#[derive(Debug, Clone, Serialize, Default)]
pub struct BandSummary {
    /// The band.
    pub band: String,
    /// Cases.
    pub cases: usize,
    /// Successes.
    pub success: usize,
    /// Wrong merges.
    pub wrong: usize,
    /// Refusals.
    pub refused: usize,
    /// Of the refusals, those where two distinct transforms passed verification (a self-similar
    /// world: the views hold the same walls in two places).
    pub ambiguous: usize,
    /// Of the cases, those whose answer another transform fits as well
    /// ([`CaseResult::indistinguishable`]).
    pub indistinguishable: usize,
    /// Success share (for different places: refusal share).
    pub rate: f64,
    /// Success share of the cases that are not indistinguishable.
    pub rate_distinguishable: f64,
    /// Median alignment time (ms).
    pub median_ms: f64,
}

/// The overlap bands of the report.
pub const BANDS: [(f64, f64); 4] = [(0.2, 0.4), (0.4, 0.6), (0.6, 0.8), (0.8, 0.9)];

/// The band of the pairs of different places.
pub const DIFFERENT: &str = "different places";

fn band_name(overlap: Option<f64>) -> String {
    match overlap {
        None => DIFFERENT.into(),
        Some(o) => BANDS
            .iter()
            .find(|(lo, hi)| o >= *lo && o < *hi + 1e-9)
            .map_or("other".into(), |(lo, hi)| {
                format!("{:.0}-{:.0}%", lo * 100.0, hi * 100.0)
            }),
    }
}

/// Keeps walls that face free space (what a lidar can see); other walls become unknown.
pub fn visible_walls(map: &OccupancyGrid) -> OccupancyGrid {
    let g = *map.geometry();
    let states = map.states();
    let (w, h) = (g.width(), g.height());
    let out: Vec<CellState> = (0..g.len())
        .map(|i| {
            if states[i] != CellState::Occupied {
                return states[i];
            }
            let (c, r) = g.col_row(i);
            let faces_free = [(-1i64, 0i64), (1, 0), (0, -1), (0, 1)]
                .iter()
                .any(|(dx, dy)| {
                    let (x, y) = (c as i64 + dx, r as i64 + dy);
                    x >= 0
                        && y >= 0
                        && (x as usize) < w
                        && (y as usize) < h
                        && states[y as usize * w + x as usize] == CellState::Free
                });
            if faces_free {
                CellState::Occupied
            } else {
                CellState::Unknown
            }
        })
        .collect();
    OccupancyGrid::from_states(g, &out)
}

/// A view of `source` whose frame has pose `frame` in the source's frame: `size` metres of cells of
/// `resolution`, with seeded noise.
pub fn cut_view(
    source: &OccupancyGrid,
    frame: &Pose2,
    size: (f64, f64),
    resolution: f64,
    rng: &mut ChaCha8Rng,
) -> OccupancyGrid {
    let geometry = GridGeometry::new(
        resolution,
        Pose2::identity(),
        (size.0 / resolution).round() as usize,
        (size.1 / resolution).round() as usize,
    )
    .expect("positive view size");
    let placed = PlacedGrid {
        grid: source,
        pose: frame.inverse(),
    };
    let mut states = placed.states_on(&geometry);
    for s in &mut states {
        match *s {
            CellState::Occupied if rng.random_bool(0.05) => *s = CellState::Unknown,
            CellState::Free if rng.random_bool(0.02) => *s = CellState::Unknown,
            _ => {}
        }
    }
    OccupancyGrid::from_states(geometry, &states)
}

fn overlap_of(size: (f64, f64), a: &Pose2, b: &Pose2) -> f64 {
    // Share of B's rectangle inside A's, on a 20 × 20 lattice of B.
    let to_a = a.inverse() * b;
    let n = 20;
    let mut inside = 0;
    for i in 0..n {
        for j in 0..n {
            let p = to_a
                * nalgebra::Point2::new(
                    (i as f64 + 0.5) / n as f64 * size.0,
                    (j as f64 + 0.5) / n as f64 * size.1,
                );
            if p.x >= 0.0 && p.y >= 0.0 && p.x <= size.0 && p.y <= size.1 {
                inside += 1;
            }
        }
    }
    inside as f64 / (n * n) as f64
}

fn random_frame(source: &Source, rng: &mut ChaCha8Rng) -> Pose2 {
    let (w, h) = source.map.geometry().extent();
    let (vw, vh) = source.view_size;
    let o = source.map.geometry().origin();
    let theta = rng.random_range(-std::f64::consts::PI..std::f64::consts::PI);
    // The view's centre somewhere in the map; its frame is its corner.
    let centre = o * nalgebra::Point2::new(
        rng.random_range(0.3 * w..0.7 * w),
        rng.random_range(0.3 * h..0.7 * h),
    );
    let (s, c) = theta.sin_cos();
    let corner = (-vw / 2.0 * c + vh / 2.0 * s, -vw / 2.0 * s - vh / 2.0 * c);
    pose(centre.x + corner.0, centre.y + corner.1, theta)
}

/// A pair of overlapping views of `source` with an overlap in [lo, hi), the second at `scale`
/// times the cell size; `None` if no placement was found.
pub fn overlapping_case(
    source: &Source,
    (lo, hi): (f64, f64),
    scale: f64,
    rng: &mut ChaCha8Rng,
) -> Option<Case> {
    let size = source.view_size;
    for _ in 0..2000 {
        let fa = random_frame(source, rng);
        let fb = random_frame(source, rng);
        let overlap = overlap_of(size, &fa, &fb);
        if overlap < lo || overlap >= hi {
            continue;
        }
        let a = cut_view(&source.map, &fa, size, source.view_resolution, rng);
        let b = cut_view(&source.map, &fb, size, source.view_resolution * scale, rng);
        return Some(Case {
            a,
            b,
            truth: Some(fa.inverse() * fb),
            overlap,
            label: source.name.clone(),
        });
    }
    None
}

/// A pair of views of different places: of two sources, or of one source's disjoint parts.
pub fn different_places_case(
    first: &Source,
    second: &Source,
    scale: f64,
    rng: &mut ChaCha8Rng,
) -> Option<Case> {
    for _ in 0..2000 {
        let fa = random_frame(first, rng);
        let fb = random_frame(second, rng);
        if first.name == second.name && overlap_of(first.view_size, &fa, &fb) > 0.0 {
            continue;
        }
        let a = cut_view(&first.map, &fa, first.view_size, first.view_resolution, rng);
        let b = cut_view(
            &second.map,
            &fb,
            second.view_size,
            first.view_resolution * scale,
            rng,
        );
        return Some(Case {
            a,
            b,
            truth: None,
            overlap: 0.0,
            label: format!("{} vs {}", first.name, second.name),
        });
    }
    None
}

/// Aligns one case and judges it.
pub fn run_case(case: &Case, options: &AlignOptions) -> CaseResult {
    let started = Instant::now();
    let alignment = align(&case.a, &case.b, options, None);
    let millis = started.elapsed().as_secs_f64() * 1e3;
    let cell = case
        .a
        .geometry()
        .resolution()
        .max(case.b.geometry().resolution());
    let scale = case.b.geometry().resolution() / case.a.geometry().resolution();
    // Rotation (degrees) and translation (cells) from the answer, for a case that has one.
    let errors = |found: &Pose2| {
        case.truth.map(|truth| {
            let (fx, fy, ft) = xy_theta(found);
            let (tx, ty, tt) = xy_theta(&truth);
            (
                angle_distance(ft, tt).to_degrees(),
                (fx - tx).hypot(fy - ty) / cell,
            )
        })
    };
    let succeeds = |(rot, trans): (f64, f64)| rot <= SUCCESS_DEG && trans <= SUCCESS_CELLS;
    let (outcome, rot, trans) = match (alignment.status, alignment.transform()) {
        (AlignStatus::Aligned, Some(found)) => match errors(&found) {
            Some(e) if succeeds(e) => (Outcome::Success, Some(e.0), Some(e.1)),
            Some(e) => (Outcome::WrongMerge, Some(e.0), Some(e.1)),
            None => (Outcome::WrongMerge, None, None),
        },
        _ => (Outcome::Refused, None, None),
    };
    let close = |h: &super::align::Hypothesis| errors(&h.transform).is_some_and(succeeds);
    let truth_rank = alignment.hypotheses.iter().position(close);
    // The answer refined from itself and from a search around it, whichever fits better: the
    // search can leave a small overlap's answer for a neighbouring optimum of the coarse field.
    let truth_fit = case.truth.and_then(|t| {
        let searched = align_near(&case.a, &case.b, options, &t)
            .hypotheses
            .into_iter()
            .find(|h| close(h));
        let direct = refine_at(&case.a, &case.b, options, &t).filter(|h| close(h));
        searched.into_iter().chain(direct).max_by(|x, y| {
            let (x, y) = (x.judged(alignment.rigid), y.judged(alignment.rigid));
            x.0.cmp(&y.0).then(x.1.total_cmp(&y.1))
        })
    });
    let indistinguishable = truth_fit.is_some_and(|t| {
        let (_, truth_score) = t.judged(alignment.rigid);
        alignment.hypotheses.iter().any(|h| {
            let (valid, score) = h.judged(alignment.rigid);
            valid && !close(h) && score >= truth_score
        })
    });
    CaseResult {
        truth_fit,
        indistinguishable,
        best: alignment.hypotheses.first().copied(),
        second: alignment.hypotheses.get(1).copied(),
        truth_hypothesis: truth_rank.map(|i| alignment.hypotheses[i]),
        truth_rank,
        label: case.label.clone(),
        band: band_name(case.truth.map(|_| case.overlap)),
        scale,
        outcome,
        status: alignment.status,
        rotation_error_deg: rot,
        translation_error_cells: trans,
        near_miss: outcome == Outcome::WrongMerge
            && rot.is_some_and(|r| r <= NEAR_MISS_DEG)
            && trans.is_some_and(|t| t <= NEAR_MISS_CELLS),
        millis,
    }
}

/// Per-band counts of `results` (a band per overlap range and scale, and one for different places).
pub fn summarise(results: &[CaseResult]) -> Vec<BandSummary> {
    grouped(results, |r| format!("{} (scale {})", r.band, r.scale))
}

/// Per-source counts of the overlapping cases of `results` (pairs of different places apart).
pub fn summarise_sources(results: &[CaseResult]) -> Vec<BandSummary> {
    grouped(results, |r| {
        if r.band == DIFFERENT {
            DIFFERENT.to_string()
        } else {
            r.label.clone()
        }
    })
}

fn grouped(results: &[CaseResult], key: impl Fn(&CaseResult) -> String) -> Vec<BandSummary> {
    let mut keys: Vec<String> = results.iter().map(&key).collect();
    keys.sort();
    keys.dedup();
    keys.into_iter()
        .map(|k| {
            let rs: Vec<&CaseResult> = results.iter().filter(|r| key(r) == k).collect();
            let count = |o: Outcome| rs.iter().filter(|r| r.outcome == o).count();
            let mut times: Vec<f64> = rs.iter().map(|r| r.millis).collect();
            times.sort_by(f64::total_cmp);
            let (success, wrong, refused) = (
                count(Outcome::Success),
                count(Outcome::WrongMerge),
                count(Outcome::Refused),
            );
            let different = rs.iter().all(|r| r.band == DIFFERENT);
            let indistinguishable = rs.iter().filter(|r| r.indistinguishable).count();
            let distinguishable_success = rs
                .iter()
                .filter(|r| !r.indistinguishable && r.outcome == Outcome::Success)
                .count();
            BandSummary {
                indistinguishable,
                rate_distinguishable: if different {
                    refused as f64 / rs.len().max(1) as f64
                } else {
                    distinguishable_success as f64 / (rs.len() - indistinguishable).max(1) as f64
                },
                band: k,
                cases: rs.len(),
                success,
                wrong,
                refused,
                ambiguous: rs
                    .iter()
                    .filter(|r| r.outcome == Outcome::Refused && r.status == AlignStatus::Ambiguous)
                    .count(),
                rate: if different { refused } else { success } as f64 / rs.len().max(1) as f64,
                median_ms: times.get(times.len() / 2).copied().unwrap_or(0.0),
            }
        })
        .collect()
}

/// Every case of a run: for each source, `per_band` pairs in each overlap band at scales 1 and 2,
/// and `different` pairs of different places per source.
pub fn cases(sources: &[Source], per_band: usize, different: usize, seed: u64) -> Vec<Case> {
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let mut out = Vec::new();
    for (i, s) in sources.iter().enumerate() {
        for band in BANDS {
            for scale in [1.0, 2.0] {
                for _ in 0..per_band {
                    out.extend(overlapping_case(s, band, scale, &mut rng));
                }
            }
        }
        for k in 0..different {
            let other =
                &sources[(i + 1 + k % sources.len().max(2).saturating_sub(1)) % sources.len()];
            let scale = if k % 2 == 0 { 1.0 } else { 2.0 };
            out.extend(different_places_case(s, other, scale, &mut rng));
        }
    }
    out
}

/// A whole map from an image read as map_server reads a trinary map (p = (255 − v) / 255,
/// occupied above 0.65, free below 0.196, unknown between), at `resolution`.
pub fn map_from_image(path: &std::path::Path, resolution: f64) -> crate::Result<OccupancyGrid> {
    let img = crate::grid::map_server::read_gray_image(path)?;
    let geometry = GridGeometry::new(resolution, Pose2::identity(), img.width, img.height)
        .ok_or_else(|| crate::Error::bad_input(path, "bad resolution"))?;
    let mut states = vec![CellState::Unknown; geometry.len()];
    for row in 0..img.height {
        for col in 0..img.width {
            // Images are stored top row first; grids bottom row first.
            let v = img.value[(img.height - 1 - row) * img.width + col];
            let p = (255.0 - v as f64) / 255.0;
            states[geometry.index(col, row)] = if p > 0.65 {
                CellState::Occupied
            } else if p < 0.196 {
                CellState::Free
            } else {
                CellState::Unknown
            };
        }
    }
    Ok(visible_walls(&OccupancyGrid::from_states(
        geometry, &states,
    )))
}

fn source(name: &str, map: OccupancyGrid, view_resolution: f64) -> Source {
    let (w, h) = map.geometry().extent();
    let side = |e: f64| (0.5 * e).clamp(5.0, 20.0).min(e);
    Source {
        name: name.into(),
        map,
        view_resolution,
        view_size: (side(w), side(h)),
    }
}

/// The maps the harness uses: the classroom drawn by this project, and, when `data` (the shared
/// `data/maps` folder) is given and readable, Stage's cave, autolab, hospital section and simple
/// rooms, the Willow Garage SLAM map and the TurtleBot3 map (near-symmetric).
pub fn standard_sources(data: Option<&std::path::Path>) -> Vec<Source> {
    let classroom = crate::world::designs::classroom().to_map().to_occupancy();
    let mut out = vec![source("classroom", visible_walls(&classroom), 0.04)];
    let Some(dir) = data else {
        return out;
    };
    let images = [
        ("cave", "cave.png", 16.0 / 500.0, 0.05),
        ("autolab", "autolab.png", 20.0 / 809.0, 0.05),
        ("hospital", "hospital_section.png", 0.05, 0.05),
        ("simple_rooms", "simple_rooms.png", 0.05, 0.05),
        ("willow", "willow-full.pgm", 0.1, 0.1),
    ];
    for (name, file, res, view) in images {
        if let Ok(map) = map_from_image(&dir.join(file), res) {
            out.push(source(name, map, view));
        }
    }
    if let Ok(m) = crate::grid::MapServerMap::load(&dir.join("tb3_map.yaml")) {
        out.push(source("tb3", visible_walls(&m.to_occupancy()), 0.05));
    }
    out
}
