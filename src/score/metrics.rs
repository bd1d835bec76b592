//! Map quality against the truth, computed on the truth's extent at the coarser of the two
//! resolutions ([`evaluation_geometry`]). Both are resampled onto that grid by
//! [`crate::grid::resample`] (nearest cell when the source is finer or equal, the strongest of
//! k × k looks when it is coarser), so maps and truths of any resolutions compare, and a wall one
//! map cell off is within the one-cell tolerance whichever grid is finer.
//!
//! Definitions (every count is over evaluation cells; "known" means the map says free or occupied):
//! - occupied / free precision, recall, F1: the confusion of map and truth over the known cells;
//! - occupied F1 within k cells: a map wall is correct when a truth wall is within k cells
//!   (Euclidean, centre to centre), a truth wall is found when a map wall is within k cells; truth
//!   walls count only where the map knows a cell within k cells (the part of the world it saw);
//! - Cohen's κ of the occupied / free labels over the known cells;
//! - acceptance index (Birk & Carpin) against the truth: agree / (agree + disagree) over known cells;
//! - coverage: share of the truth's free cells that the map knows as free;
//! - wall distances: from each map wall to the nearest truth wall and back (over the truth walls
//!   counted for recall), mean (chamfer) and 95th percentile (Hausdorff-95), in metres;
//! - false-free rate: share of the map's free cells that are truth walls.

use crate::grid::distance::squared_distance_transform;
use crate::grid::resample::PlacedGrid;
use crate::grid::{CellState, GridGeometry, OccupancyGrid};
use crate::pose::Pose2;
use serde::Serialize;

/// Precision, recall and F1 of one class.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct ClassScore {
    /// Share of the map's cells of this class that are right.
    pub precision: f64,
    /// Share of the truth's cells of this class that the map has.
    pub recall: f64,
    /// Harmonic mean of precision and recall.
    pub f1: f64,
}

impl ClassScore {
    fn new(right: usize, claimed: usize, actual: usize) -> Self {
        let precision = ratio(right, claimed);
        let recall = ratio(right, actual);
        let f1 = if precision + recall > 0.0 {
            2.0 * precision * recall / (precision + recall)
        } else {
            0.0
        };
        Self {
            precision,
            recall,
            f1,
        }
    }
}

fn ratio(a: usize, b: usize) -> f64 {
    if b == 0 { 0.0 } else { a as f64 / b as f64 }
}

/// Every metric of one map against the truth.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct MapScore {
    /// Cell size of the grid the map and the truth were compared on (m): the coarser of the two.
    pub evaluated_resolution_m: f64,
    /// Truth cells the map knows.
    pub known_cells: usize,
    /// Occupied class, exact cells.
    pub occupied: ClassScore,
    /// Free class, exact cells.
    pub free: ClassScore,
    /// Occupied class, one cell of tolerance.
    pub occupied_tol1: ClassScore,
    /// Occupied class, two cells of tolerance.
    pub occupied_tol2: ClassScore,
    /// Cohen's κ of occupied / free over the known cells.
    pub kappa: f64,
    /// Birk & Carpin acceptance index against the truth.
    pub acceptance: f64,
    /// Share of the truth's free cells known free.
    pub coverage: f64,
    /// Mean distance (m) from map walls to truth walls.
    pub chamfer_map_to_truth_m: f64,
    /// Mean distance (m) from truth walls to map walls.
    pub chamfer_truth_to_map_m: f64,
    /// 95th percentile of map-wall-to-truth-wall distances (m).
    pub hausdorff95_map_to_truth_m: f64,
    /// 95th percentile of truth-wall-to-map-wall distances (m).
    pub hausdorff95_truth_to_map_m: f64,
    /// Share of the map's free cells that are truth walls.
    pub false_free_rate: f64,
}

/// The grid both are compared on: the truth's extent and frame, at the coarser of the two
/// resolutions, so that "one cell" of tolerance is one cell of the coarser map and a map is not
/// penalised for walls thinner than its cells can draw. Both are resampled onto it with the max rule.
pub fn evaluation_geometry(map: &GridGeometry, truth: &GridGeometry) -> GridGeometry {
    if map.resolution() <= truth.resolution() {
        return *truth;
    }
    let (ex, ey) = truth.extent();
    let res = map.resolution();
    GridGeometry::new(
        res,
        *truth.origin(),
        (ex / res - 1e-9).ceil().max(1.0) as usize,
        (ey / res - 1e-9).ceil().max(1.0) as usize,
    )
    .expect("a positive resolution and a finite origin")
}

/// Scores `map`, whose frame has pose `map_in_truth` in the truth's frame, against `truth`
/// (whose cells are all known: walls occupied, the rest free).
pub fn score_map(map: &OccupancyGrid, map_in_truth: &Pose2, truth: &OccupancyGrid) -> MapScore {
    let g = &evaluation_geometry(map.geometry(), truth.geometry());
    let res = g.resolution();
    let seen = PlacedGrid {
        grid: map,
        pose: *map_in_truth,
    }
    .states_on(g);
    let truth_states = PlacedGrid::unmoved(truth).states_on(g);
    let (w, h) = (g.width(), g.height());
    let (mut tp, mut fp, mut fneg, mut tn) = (0usize, 0usize, 0usize, 0usize);
    let mut truth_free = 0usize;
    for (m, t) in seen.iter().zip(&truth_states) {
        let t_occ = *t == CellState::Occupied;
        truth_free += usize::from(!t_occ);
        match (m, t_occ) {
            (CellState::Occupied, true) => tp += 1,
            (CellState::Occupied, false) => fp += 1,
            (CellState::Free, true) => fneg += 1,
            (CellState::Free, false) => tn += 1,
            (CellState::Unknown, _) => {}
        }
    }
    let known = tp + fp + fneg + tn;
    let map_walls: Vec<bool> = seen.iter().map(|&s| s == CellState::Occupied).collect();
    let truth_walls: Vec<bool> = truth_states
        .iter()
        .map(|&s| s == CellState::Occupied)
        .collect();
    let known_mask: Vec<bool> = seen.iter().map(|&s| s != CellState::Unknown).collect();
    let to_truth = squared_distance_transform(w, h, &truth_walls);
    let to_map = squared_distance_transform(w, h, &map_walls);
    let to_known = squared_distance_transform(w, h, &known_mask);
    let tolerance = |k: f32| {
        let k2 = k * k;
        let claimed = map_walls.iter().filter(|&&m| m).count();
        let right = (0..w * h)
            .filter(|&i| map_walls[i] && to_truth[i] <= k2)
            .count();
        let actual: Vec<usize> = (0..w * h)
            .filter(|&i| truth_walls[i] && to_known[i] <= k2)
            .collect();
        let found = actual.iter().filter(|&&i| to_map[i] <= k2).count();
        let p = ratio(right, claimed);
        let r = ratio(found, actual.len());
        ClassScore {
            precision: p,
            recall: r,
            f1: if p + r > 0.0 {
                2.0 * p * r / (p + r)
            } else {
                0.0
            },
        }
    };
    let distances =
        |from: &[bool], field: &[f32], restrict: &dyn Fn(usize) -> bool| -> (f64, f64) {
            let mut d: Vec<f64> = (0..w * h)
                .filter(|&i| from[i] && restrict(i) && field[i].is_finite())
                .map(|i| f64::from(field[i].sqrt()) * res)
                .collect();
            if d.is_empty() {
                return (f64::NAN, f64::NAN);
            }
            d.sort_by(f64::total_cmp);
            let mean = d.iter().sum::<f64>() / d.len() as f64;
            let p95 = d[((d.len() as f64 * 0.95).ceil() as usize).clamp(1, d.len()) - 1];
            (mean, p95)
        };
    let (c_mt, h_mt) = distances(&map_walls, &to_truth, &|_| true);
    let (c_tm, h_tm) = distances(&truth_walls, &to_map, &|i| to_known[i] <= 1.0);
    let n = known as f64;
    let observed = ratio(tp + tn, known);
    let expected = if known == 0 {
        0.0
    } else {
        ((tp + fp) as f64 * (tp + fneg) as f64 + (fneg + tn) as f64 * (fp + tn) as f64) / (n * n)
    };
    MapScore {
        evaluated_resolution_m: res,
        known_cells: known,
        occupied: ClassScore::new(tp, tp + fp, tp + fneg),
        free: ClassScore::new(tn, tn + fneg, tn + fp),
        occupied_tol1: tolerance(1.0),
        occupied_tol2: tolerance(2.0),
        kappa: if expected < 1.0 {
            (observed - expected) / (1.0 - expected)
        } else {
            0.0
        },
        acceptance: observed,
        coverage: ratio(tn, truth_free),
        chamfer_map_to_truth_m: c_mt,
        chamfer_truth_to_map_m: c_tm,
        hausdorff95_map_to_truth_m: h_mt,
        hausdorff95_truth_to_map_m: h_tm,
        false_free_rate: ratio(fneg, fneg + tn),
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::grid::GridGeometry;
    use crate::pose::pose;
    use CellState::{Free as F, Occupied as O, Unknown as U};

    fn grid(res: f64, w: usize, cells: &[CellState]) -> OccupancyGrid {
        let g = GridGeometry::new(res, pose(0.0, 0.0, 0.0), w, cells.len() / w).unwrap();
        OccupancyGrid::from_states(g, cells)
    }

    /// A 6 × 1 corridor: wall, four free cells, wall.
    fn truth() -> OccupancyGrid {
        grid(0.1, 6, &[O, F, F, F, F, O])
    }

    #[test]
    fn perfect_map_scores_one_everywhere() {
        let t = truth();
        let s = score_map(&t, &Pose2::identity(), &t);
        assert_eq!(s.known_cells, 6);
        assert_eq!(
            (s.occupied.f1, s.free.f1, s.kappa, s.acceptance, s.coverage),
            (1.0, 1.0, 1.0, 1.0, 1.0)
        );
        assert_eq!(
            (
                s.chamfer_map_to_truth_m,
                s.hausdorff95_truth_to_map_m,
                s.false_free_rate
            ),
            (0.0, 0.0, 0.0)
        );
    }

    #[test]
    fn a_wall_one_cell_off_misses_exactly_but_matches_within_one_cell() {
        let t = truth();
        // The right wall drawn one cell inside; the last cell unknown.
        let m = grid(0.1, 6, &[O, F, F, F, O, U]);
        let s = score_map(&m, &Pose2::identity(), &t);
        assert_eq!(s.known_cells, 5);
        assert_eq!(s.occupied, ClassScore::new(1, 2, 1));
        assert!((s.occupied.precision - 0.5).abs() < 1e-12 && s.occupied.recall == 1.0);
        assert_eq!(s.occupied_tol1.f1, 1.0);
        assert!(
            (s.chamfer_map_to_truth_m - 0.05).abs() < 1e-9,
            "{}",
            s.chamfer_map_to_truth_m
        );
        assert!((s.coverage - 0.75).abs() < 1e-12);
        assert!((s.acceptance - 0.8).abs() < 1e-12);
        // κ: observed 0.8; expected (2·1 + 3·4) / 25 = 0.56; κ = 0.24 / 0.44.
        assert!((s.kappa - 0.24 / 0.44).abs() < 1e-9, "{}", s.kappa);
        assert_eq!(s.false_free_rate, 0.0);
    }

    #[test]
    fn free_where_the_truth_has_a_wall_is_counted_as_dangerous() {
        let t = truth();
        let m = grid(0.1, 6, &[F, F, F, F, F, O]);
        let s = score_map(&m, &Pose2::identity(), &t);
        assert!((s.false_free_rate - 0.2).abs() < 1e-12);
        assert!((s.occupied.recall - 0.5).abs() < 1e-12);
    }

    #[test]
    fn coarser_map_is_compared_on_its_own_cell_size() {
        let t = truth();
        // A 0.2 m map of three cells placed 0.2 m to the left: it covers x ∈ [-0.2, 0.4].
        let m = grid(0.2, 3, &[U, O, F]);
        let s = score_map(&m, &pose(-0.2, 0.0, 0.0), &t);
        // On 0.2 m cells the truth reads [wall, free, wall] (max rule over pairs of 0.1 m cells);
        // the map knows the first two: its wall on the truth's, its free cell on the free one.
        assert_eq!(s.evaluated_resolution_m, 0.2);
        assert_eq!(s.known_cells, 2);
        assert_eq!(s.occupied, ClassScore::new(1, 1, 1));
        assert!((s.coverage - 1.0).abs() < 1e-12);
    }

    #[test]
    fn a_wall_two_cells_off_needs_the_two_cell_tolerance_and_shows_in_every_distance() {
        // 6 × 6 cells of 0.1 m: the truth has a wall along column 1, the map along column 3,
        // and both know every cell.
        let wall_at = |x: usize| -> Vec<CellState> {
            (0..36).map(|i| if i % 6 == x { O } else { F }).collect()
        };
        let t = grid(0.1, 6, &wall_at(1));
        let m = grid(0.1, 6, &wall_at(3));
        let s = score_map(&m, &Pose2::identity(), &t);
        assert_eq!(s.occupied_tol1.f1, 0.0);
        assert_eq!(s.occupied_tol2.f1, 1.0);
        for d in [
            s.chamfer_map_to_truth_m,
            s.chamfer_truth_to_map_m,
            s.hausdorff95_map_to_truth_m,
            s.hausdorff95_truth_to_map_m,
        ] {
            assert!((d - 0.2).abs() < 1e-6, "{d}");
        }
        // Six wall cells of the truth are free in the map, of 30 free map cells.
        assert!((s.false_free_rate - 6.0 / 30.0).abs() < 1e-12);
    }
}
