//! The acceptance index of Birk & Carpin ("Merging occupancy grid maps from multiple robots",
//! Proc. IEEE 94(7), 2006): over the cells known in both maps once the second is placed in the
//! first's frame, ω = agree / (agree + disagree). With the size of that overlap it is what decides
//! whether a candidate transform is a merge or a false positive.

use crate::grid::{CellState, GridGeometry, OccupancyGrid};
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
    let mut result = Agreement {
        agree: 0,
        disagree: 0,
    };
    for_each_overlap(a, b, b_in_a, |ib, ia| match (b.state(ib), a.state(ia)) {
        (CellState::Unknown, _) | (_, CellState::Unknown) => {}
        (sb, sa) if sb == sa => result.agree += 1,
        _ => result.disagree += 1,
    });
    result
}

/// Where the centres of `b`'s cells land among `a`'s cells under `b_in_a` (the pose of `b`'s frame
/// in `a`'s frame). The map is affine in (column, row): evaluated once, then stepped, never a pose
/// product per cell.
#[derive(Debug, Clone, Copy)]
pub struct CellMap {
    origin: (f64, f64),
    along_col: (f64, f64),
    along_row: (f64, f64),
    a_width: usize,
    a_size: (f64, f64),
}

impl CellMap {
    /// The map from `b`'s cells to `a`'s.
    pub fn new(a: &GridGeometry, b: &GridGeometry, b_in_a: &Pose2) -> Self {
        let at =
            |c: f64, r: f64| a.to_cell_coords(&(b_in_a * b.from_cell_coords(c + 0.5, r + 0.5)));
        let o = at(0.0, 0.0);
        let (x, y) = (at(1.0, 0.0), at(0.0, 1.0));
        Self {
            origin: o,
            along_col: (x.0 - o.0, x.1 - o.1),
            along_row: (y.0 - o.0, y.1 - o.1),
            a_width: a.width(),
            a_size: (a.width() as f64, a.height() as f64),
        }
    }

    /// `a`'s cell coordinates (fractional, unbounded) of the centre of `b`'s cell (col, row).
    pub fn coords(&self, col: f64, row: f64) -> (f64, f64) {
        (
            self.origin.0 + row * self.along_row.0 + col * self.along_col.0,
            self.origin.1 + row * self.along_row.1 + col * self.along_col.1,
        )
    }

    /// The index in `a` of the cell under the centre of `b`'s cell (col, row), if inside `a`.
    pub fn index(&self, col: f64, row: f64) -> Option<usize> {
        let x = self.origin.0 + row * self.along_row.0 + col * self.along_col.0;
        let y = self.origin.1 + row * self.along_row.1 + col * self.along_col.1;
        (x >= 0.0 && y >= 0.0 && x < self.a_size.0 && y < self.a_size.1)
            .then(|| y as usize * self.a_width + x as usize)
    }
}

/// Calls `visit(index in b, index in a)` for every cell of `b` whose centre, placed in `a`'s frame
/// by `b_in_a`, falls inside `a`.
pub fn for_each_overlap(
    a: &OccupancyGrid,
    b: &OccupancyGrid,
    b_in_a: &Pose2,
    mut visit: impl FnMut(usize, usize),
) {
    let gb = b.geometry();
    let map = CellMap::new(a.geometry(), gb, b_in_a);
    for row in 0..gb.height() {
        for col in 0..gb.width() {
            if let Some(ia) = map.index(col as f64, row as f64) {
                visit(gb.index(col, row), ia);
            }
        }
    }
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

    #[test]
    fn stepped_agreement_equals_the_cell_by_cell_count() {
        use rand::{RngExt, SeedableRng};
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(4);
        let mut random = |w: usize, h: usize, res: f64, origin: Pose2| {
            let g = GridGeometry::new(res, origin, w, h).unwrap();
            let cells: Vec<CellState> = (0..w * h)
                .map(|_| [U, F, F, O][rng.random_range(0..4)])
                .collect();
            OccupancyGrid::from_states(g, &cells)
        };
        for k in 0..10 {
            let a = random(40, 30, 0.1, pose(-1.0, -0.5, 0.2));
            let b = random(25, 35, 0.07 + 0.01 * k as f64, pose(0.3, 0.1, -0.4));
            let t = pose(0.2 * k as f64 - 1.0, 0.5, 0.3 * k as f64);
            let (ga, gb) = (a.geometry(), b.geometry());
            let (mut agree, mut disagree) = (0, 0);
            for i in 0..gb.len() {
                let sb = b.state(i);
                if sb == U {
                    continue;
                }
                let (c, r) = gb.col_row(i);
                if let Some((ca, ra)) = ga.cell_of(&(t * gb.cell_center(c, r))) {
                    match a.state(ga.index(ca, ra)) {
                        U => {}
                        sa if sa == sb => agree += 1,
                        _ => disagree += 1,
                    }
                }
            }
            let fast = agreement(&a, &b, &t);
            // Centres within rounding of a cell border may fall either way.
            let off = fast.agree.abs_diff(agree) + fast.disagree.abs_diff(disagree);
            assert!(off <= 2, "case {k}: {fast:?} vs {agree}/{disagree}");
        }
    }
}
