//! A grid seen through another grid's cells: the one resampling rule shared by fusion and
//! scoring. Each target cell looks the source up (inverse mapping, so no target cell is left out);
//! when the target is coarser, it looks at k × k points (k = ⌈target res / source res⌉) and keeps
//! the strongest evidence, so that a wall one source cell thin is not stepped over.

use super::{CellState, GridGeometry, OccupancyGrid};
use crate::pose::Pose2;

/// Occupied over free over unknown.
pub fn max_rule(a: CellState, b: CellState) -> CellState {
    match (a, b) {
        (CellState::Occupied, _) | (_, CellState::Occupied) => CellState::Occupied,
        (CellState::Free, _) | (_, CellState::Free) => CellState::Free,
        _ => CellState::Unknown,
    }
}

/// A source grid placed in the target's frame.
#[derive(Debug, Clone, Copy)]
pub struct PlacedGrid<'a> {
    /// The map.
    pub grid: &'a OccupancyGrid,
    /// Pose of the map's frame (the frame its geometry's origin is given in) in the target frame.
    pub pose: Pose2,
}

impl<'a> PlacedGrid<'a> {
    /// A grid whose frame is the target frame.
    pub fn unmoved(grid: &'a OccupancyGrid) -> Self {
        Self {
            grid,
            pose: Pose2::identity(),
        }
    }

    /// Looks per target cell.
    pub fn looks_per_axis(&self, target: &GridGeometry) -> usize {
        (target.resolution() / self.grid.geometry().resolution() - 1e-9)
            .ceil()
            .max(1.0) as usize
    }

    /// What the source says about target cell (col, row): its state under the max rule, and its
    /// log-odds (over the looks, the most occupied evidence if any look has some, else the most free).
    pub fn look_up(
        &self,
        target: &GridGeometry,
        col: usize,
        row: usize,
        k: usize,
    ) -> (CellState, f32) {
        let g = self.grid.geometry();
        let to_source = self.pose.inverse();
        let mut state = CellState::Unknown;
        let (mut most, mut least) = (0.0f32, 0.0f32);
        for sy in 0..k {
            for sx in 0..k {
                let at = target.from_cell_coords(
                    col as f64 + (sx as f64 + 0.5) / k as f64,
                    row as f64 + (sy as f64 + 0.5) / k as f64,
                );
                let Some((c, r)) = g.cell_of(&(to_source * at)) else {
                    continue;
                };
                let i = g.index(c, r);
                let l = self.grid.log_odds()[i];
                (most, least) = (most.max(l), least.min(l));
                state = max_rule(state, self.grid.state(i));
            }
        }
        (state, if most > 0.0 { most } else { least })
    }

    /// The source's state in every cell of `target`.
    pub fn states_on(&self, target: &GridGeometry) -> Vec<CellState> {
        let k = self.looks_per_axis(target);
        let mut out = Vec::with_capacity(target.len());
        for row in 0..target.height() {
            for col in 0..target.width() {
                out.push(self.look_up(target, col, row, k).0);
            }
        }
        out
    }
}
