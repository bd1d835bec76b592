//! Fusing aligned grids into one global grid at any resolution, covering all of them, in the
//! frame the poses are given in (map 0's frame).
//!
//! Inputs are resampled by [`crate::grid::resample`]: no holes or seams at a finer resolution,
//! no lost thin walls at a coarser one (a wall then widens by at most one output cell).

pub use crate::grid::FusionRule;
use crate::grid::resample::{PlacedGrid, max_rule};
use crate::grid::{CellState, GridGeometry, OccupancyGrid, occupancy::CERTAIN_LOG_ODDS};
use crate::pose::pose;
use nalgebra::Point2;

/// The geometry of `resolution` that covers every input, axis-aligned in the output frame.
pub fn covering_geometry(inputs: &[PlacedGrid], resolution: f64) -> Option<GridGeometry> {
    let (mut lo, mut hi) = (
        Point2::new(f64::INFINITY, f64::INFINITY),
        Point2::new(f64::NEG_INFINITY, f64::NEG_INFINITY),
    );
    for p in inputs {
        for corner in p.grid.geometry().corners() {
            let q = p.pose * corner;
            lo = Point2::new(lo.x.min(q.x), lo.y.min(q.y));
            hi = Point2::new(hi.x.max(q.x), hi.y.max(q.y));
        }
    }
    if !(lo.x.is_finite() && hi.x.is_finite()) {
        return None;
    }
    let w = ((hi.x - lo.x) / resolution - 1e-9).ceil().max(1.0) as usize;
    let h = ((hi.y - lo.y) / resolution - 1e-9).ceil().max(1.0) as usize;
    GridGeometry::new(resolution, pose(lo.x, lo.y, 0.0), w, h)
}

/// Fuses `inputs` into one grid of `resolution` covering all of them. `None` without inputs or
/// with a resolution that is not a positive number.
pub fn fuse(inputs: &[PlacedGrid], resolution: f64, rule: FusionRule) -> Option<OccupancyGrid> {
    let geometry = covering_geometry(inputs, resolution)?;
    let mut states = vec![CellState::Unknown; geometry.len()];
    let mut sums = vec![0.0f32; geometry.len()];
    for p in inputs {
        let (source, log_odds) = (p.grid.states(), p.grid.log_odds());
        p.for_each_cell(&geometry, |cell, looks| {
            let mut state = CellState::Unknown;
            let (mut most, mut least) = (0.0f32, 0.0f32);
            for &i in looks {
                let l = log_odds[i];
                (most, least) = (most.max(l), least.min(l));
                state = max_rule(state, source[i]);
            }
            sums[cell] += if most > 0.0 { most } else { least };
            states[cell] = max_rule(states[cell], state);
        });
    }
    let mut out = OccupancyGrid::new(geometry);
    for ((l, state), sum) in out.log_odds_mut().iter_mut().zip(&states).zip(&sums) {
        *l = match rule {
            FusionRule::LogOdds => *sum,
            FusionRule::Max => match state {
                CellState::Unknown => 0.0,
                CellState::Free => -CERTAIN_LOG_ODDS,
                CellState::Occupied => CERTAIN_LOG_ODDS,
            },
        };
    }
    Some(out)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::grid::occupancy::log_odds;
    use CellState::{Free as F, Occupied as O, Unknown as U};

    fn grid(res: f64, w: usize, cells: &[CellState]) -> OccupancyGrid {
        let g = GridGeometry::new(res, pose(0.0, 0.0, 0.0), w, cells.len() / w).unwrap();
        OccupancyGrid::from_states(g, cells)
    }

    #[test]
    fn max_rule_puts_occupied_over_free_over_unknown() {
        let a = grid(1.0, 3, &[O, F, U]);
        let b = grid(1.0, 3, &[F, U, F]);
        let placed = [PlacedGrid::unmoved(&a), PlacedGrid::unmoved(&b)];
        let out = fuse(&placed, 1.0, FusionRule::Max).unwrap();
        assert_eq!(out.states(), vec![O, F, F]);
        assert_eq!(out.geometry().width(), 3);
    }

    #[test]
    fn log_odds_rule_adds_evidence() {
        let g = GridGeometry::new(1.0, pose(0.0, 0.0, 0.0), 2, 1).unwrap();
        let mut a = OccupancyGrid::new(g);
        let mut b = OccupancyGrid::new(g);
        a.log_odds_mut()
            .copy_from_slice(&[log_odds(0.6), log_odds(0.6)]);
        b.log_odds_mut()
            .copy_from_slice(&[log_odds(0.6), log_odds(0.3)]);
        let placed = [PlacedGrid::unmoved(&a), PlacedGrid::unmoved(&b)];
        let out = fuse(&placed, 1.0, FusionRule::LogOdds).unwrap();
        // Two weak "occupied" readings make a confident one; a weak one and a "free" one cancel out.
        assert!((out.log_odds()[0] - 2.0 * log_odds(0.6)).abs() < 1e-6);
        assert_eq!(out.states(), vec![O, U]);
    }

    #[test]
    fn placed_grid_lands_where_its_pose_says() {
        let a = grid(1.0, 2, &[F, F]);
        let b = grid(1.0, 1, &[O]);
        // b's frame is 3 m to the right and turned 90°: its cell (0, 0) covers x ∈ [2, 3], y ∈ [0, 1].
        let placed = [
            PlacedGrid::unmoved(&a),
            PlacedGrid {
                grid: &b,
                pose: pose(3.0, 0.0, std::f64::consts::FRAC_PI_2),
            },
        ];
        let out = fuse(&placed, 1.0, FusionRule::Max).unwrap();
        assert_eq!((out.geometry().width(), out.geometry().height()), (3, 1));
        assert_eq!(out.states(), vec![F, F, O]);
    }

    #[test]
    fn finer_output_has_no_holes_and_coarser_output_keeps_thin_walls() {
        // A 0.04 m map with a one-cell wall column fused at 0.01 m and at 0.08 m.
        let n = 8;
        let cells: Vec<CellState> = (0..n * n).map(|i| if i % n == 3 { O } else { F }).collect();
        let m = grid(0.04, n, &cells);
        let placed = [PlacedGrid::unmoved(&m)];
        let fine = fuse(&placed, 0.01, FusionRule::Max).unwrap();
        assert_eq!(fine.geometry().width(), 32);
        let fine_states = fine.states();
        assert!(
            fine_states.iter().all(|&s| s != U),
            "holes in the finer map"
        );
        let wall_cols: Vec<usize> = (0..32).filter(|&c| fine_states[c] == O).collect();
        assert_eq!(wall_cols, vec![12, 13, 14, 15], "the wall keeps its width");
        let coarse = fuse(&placed, 0.08, FusionRule::Max).unwrap();
        let coarse_states = coarse.states();
        assert_eq!(coarse.geometry().width(), 4);
        for row in 0..4 {
            assert_eq!(coarse_states[row * 4 + 1], O, "thin wall lost at row {row}");
            assert_eq!(coarse_states[row * 4], F);
        }
    }
}
