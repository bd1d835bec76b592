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

    /// The source's state in every cell of `target` (the same rule as [`Self::look_up`]).
    pub fn states_on(&self, target: &GridGeometry) -> Vec<CellState> {
        let source = self.grid.states();
        let mut out = vec![CellState::Unknown; target.len()];
        self.for_each_cell(target, |cell, looks| {
            let mut state = CellState::Unknown;
            for &i in looks {
                state = max_rule(state, source[i]);
                if state == CellState::Occupied {
                    break;
                }
            }
            out[cell] = state;
        });
        out
    }

    /// Calls `f(target cell index, source indices of its looks)` for every cell of `target` that
    /// has at least one look inside the source (the looks of [`Self::look_up`]), in row-major
    /// order.
    ///
    /// The map from target cell coordinates to source cell coordinates is affine, so it is
    /// evaluated once and then stepped, and only the rows and columns that the source's footprint
    /// covers are visited: no per-look pose algebra (scoring a 3329 × 2177 global map looks up 29
    /// million points; a robot's map fills a fraction of the global one).
    pub fn for_each_cell(&self, target: &GridGeometry, mut f: impl FnMut(usize, &[usize])) {
        let k = self.looks_per_axis(target);
        let g = self.grid.geometry();
        let to_source = self.pose.inverse();
        let at = |u: f64, v: f64| -> (f64, f64) {
            g.to_cell_coords(&(to_source * target.from_cell_coords(u, v)))
        };
        let origin = at(0.0, 0.0);
        let (du, dv) = {
            let a = at(1.0, 0.0);
            let b = at(0.0, 1.0);
            (
                (a.0 - origin.0, a.1 - origin.1),
                (b.0 - origin.0, b.1 - origin.1),
            )
        };
        let (w, h) = (g.width() as f64, g.height() as f64);
        let offsets: Vec<(f64, f64)> = (0..k * k)
            .map(|i| {
                let (sx, sy) = ((i % k) as f64 + 0.5, (i / k) as f64 + 0.5);
                let (u, v) = (sx / k as f64, sy / k as f64);
                (u * du.0 + v * dv.0, u * du.1 + v * dv.1)
            })
            .collect();
        let (cols, rows) = self.footprint(target);
        let mut looks = Vec::with_capacity(k * k);
        for row in rows {
            let r = row as f64;
            let (rx, ry) = (origin.0 + r * dv.0, origin.1 + r * dv.1);
            for col in cols.clone() {
                let c = col as f64;
                let (x, y) = (rx + c * du.0, ry + c * du.1);
                looks.clear();
                for &(ox, oy) in &offsets {
                    let (sx, sy) = (x + ox, y + oy);
                    if sx < 0.0 || sy < 0.0 || sx >= w || sy >= h {
                        continue;
                    }
                    looks.push(sy as usize * g.width() + sx as usize);
                }
                if !looks.is_empty() {
                    f(row * target.width() + col, &looks);
                }
            }
        }
    }

    /// The columns and rows of `target` that the source's corners span, a cell wider each way
    /// (rounding), clamped to the target.
    fn footprint(&self, target: &GridGeometry) -> (std::ops::Range<usize>, std::ops::Range<usize>) {
        let (mut lo, mut hi) = (
            (f64::INFINITY, f64::INFINITY),
            (f64::NEG_INFINITY, f64::NEG_INFINITY),
        );
        for corner in self.grid.geometry().corners() {
            let (u, v) = target.to_cell_coords(&(self.pose * corner));
            lo = (lo.0.min(u), lo.1.min(v));
            hi = (hi.0.max(u), hi.1.max(v));
        }
        let span = |lo: f64, hi: f64, n: usize| {
            if !(lo.is_finite() && hi.is_finite()) {
                return 0..0;
            }
            let first = (lo.floor() - 1.0).clamp(0.0, n as f64) as usize;
            let last = (hi.ceil() + 1.0).clamp(0.0, n as f64) as usize;
            first..last.max(first)
        };
        (
            span(lo.0, hi.0, target.width()),
            span(lo.1, hi.1, target.height()),
        )
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::pose::pose;
    use rand::{RngExt, SeedableRng};

    #[test]
    fn stepped_states_equal_the_looks_one_by_one() {
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(3);
        for case in 0..20 {
            let g = GridGeometry::new(0.05, pose(-1.0, 0.5, 0.3), 37, 23).unwrap();
            let states: Vec<CellState> = (0..g.len())
                .map(|_| match rng.random_range(0..3) {
                    0 => CellState::Unknown,
                    1 => CellState::Free,
                    _ => CellState::Occupied,
                })
                .collect();
            let grid = OccupancyGrid::from_states(g, &states);
            let placed = PlacedGrid {
                grid: &grid,
                pose: pose(
                    rng.random_range(-1.0..1.0),
                    rng.random_range(-1.0..1.0),
                    rng.random_range(-3.0..3.0),
                ),
            };
            let res = [0.02, 0.05, 0.11][case % 3];
            let target = GridGeometry::new(
                res,
                pose(-2.0, -2.0, 0.0),
                (4.0 / res) as usize,
                (4.0 / res) as usize,
            )
            .unwrap();
            let k = placed.looks_per_axis(&target);
            let fast = placed.states_on(&target);
            let mut differ = 0;
            for row in 0..target.height() {
                for col in 0..target.width() {
                    if fast[row * target.width() + col] != placed.look_up(&target, col, row, k).0 {
                        differ += 1;
                    }
                }
            }
            // Only looks within rounding of a cell border may fall the other way.
            assert!(
                differ * 1000 <= target.len(),
                "case {case}: {differ} of {}",
                target.len()
            );
        }
    }
}
