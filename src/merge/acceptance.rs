//! The acceptance index of Birk & Carpin ("Merging occupancy grid maps from multiple robots",
//! Proc. IEEE 94(7), 2006): over the cells known in both maps once the second is placed in the
//! first's frame, ω = agree / (agree + disagree). With the size of that overlap it is what decides
//! whether a candidate transform is a merge or a false positive.

use crate::grid::{CellState, OccupancyGrid};
use crate::pose::Pose2;

/// How two placed maps agree.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Agreement {
    /// Cells known in both with the same state.
    pub agree: usize,
    /// Cells known in both with different states.
    pub disagree: usize,
}

impl Agreement {
    /// ω = agree / (agree + disagree); 0 without overlap.
    pub fn acceptance(&self) -> f64 {
        let n = self.agree + self.disagree;
        if n == 0 {
            0.0
        } else {
            self.agree as f64 / n as f64
        }
    }

    /// Cells known in both maps.
    pub fn overlap(&self) -> usize {
        self.agree + self.disagree
    }
}

/// Agreement of `b` placed in `a`'s frame by `b_in_a` (the pose of `b`'s frame in `a`'s frame).
/// Each known cell of `b` is compared with the cell of `a` under its centre.
pub fn agreement(a: &OccupancyGrid, b: &OccupancyGrid, b_in_a: &Pose2) -> Agreement {
    let (ga, gb) = (a.geometry(), b.geometry());
    let mut result = Agreement {
        agree: 0,
        disagree: 0,
    };
    for index in 0..gb.len() {
        let sb = b.state(index);
        if sb == CellState::Unknown {
            continue;
        }
        let (col, row) = gb.col_row(index);
        let p = b_in_a * gb.cell_center(col, row);
        let Some((ca, ra)) = ga.cell_of(&p) else {
            continue;
        };
        match a.state(ga.index(ca, ra)) {
            CellState::Unknown => {}
            sa if sa == sb => result.agree += 1,
            _ => result.disagree += 1,
        }
    }
    result
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::grid::GridGeometry;
    use crate::pose::pose;
    use CellState::{Free as F, Occupied as O, Unknown as U};

    fn grid(w: usize, cells: &[CellState]) -> OccupancyGrid {
        let g = GridGeometry::new(1.0, pose(0.0, 0.0, 0.0), w, cells.len() / w).unwrap();
        OccupancyGrid::from_states(g, cells)
    }

    #[test]
    fn counts_agreement_over_cells_known_in_both() {
        // Rows bottom-up. a: a wall column at x = 2; b: the same room shifted by one cell.
        let a = grid(4, &[F, F, O, U, F, F, O, U]);
        let b = grid(4, &[F, O, U, U, F, O, F, U]);
        let at_identity = agreement(&a, &b, &pose(0.0, 0.0, 0.0));
        assert_eq!(
            at_identity,
            Agreement {
                agree: 2,
                disagree: 3
            }
        );
        let shifted = agreement(&a, &b, &pose(1.0, 0.0, 0.0));
        // b's cells land one column right: F→(1), O→(2) in both rows, the extra F → (3) unknown in a.
        assert_eq!(
            shifted,
            Agreement {
                agree: 4,
                disagree: 0
            }
        );
        assert_eq!(shifted.acceptance(), 1.0);
        assert_eq!(agreement(&a, &b, &pose(10.0, 0.0, 0.0)).overlap(), 0);
    }
}
