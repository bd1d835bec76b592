//! A grid seen through another grid's cells: the one resampling rule shared by fusion and
//! scoring. Each target cell looks the source up (inverse mapping, so no target cell is left out);
//! when the target is coarser, it looks at k × k points (k = ⌈target res / source res⌉) and keeps
//! the strongest evidence, so that a wall one source cell thin is not stepped over.

use super::{CellState, GridGeometry, OccupancyGrid};
use crate::pose::Pose2;

/// Occupied over free over unknown.
#[inline]
pub fn max_rule(a: CellState, b: CellState) -> CellState {
    a.max(b)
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
        let lattice = Lattice::new(self, target);
        if lattice.is_separable() {
            self.separable_states(target, &lattice, &source, &mut out);
            return out;
        }
        self.for_each_look(target, &lattice, |cell, looks| {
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

    /// [`Self::states_on`] when the looks' source columns depend on the target column alone and
    /// their rows on the target row alone (source, target and placement all unrotated): each
    /// source row is reduced over each target column's looks once, and each target cell takes the
    /// strongest of its rows' reductions. The looks are those of the general rule, computed with
    /// the same arithmetic, so the states are the same bit for bit.
    fn separable_states(
        &self,
        target: &GridGeometry,
        lattice: &Lattice,
        source: &[CellState],
        out: &mut [CellState],
    ) {
        let g = self.grid.geometry();
        let (cols, rows) = self.footprint(target);
        let k = lattice.k;
        let inside = |at: f64, n: usize| (at >= 0.0 && at < n as f64).then_some(at as usize);
        // Source columns looked at by each target column of the footprint, k per column (those
        // outside the source left out), and the source rows of each target row likewise.
        let col_looks: Vec<Vec<usize>> = cols
            .clone()
            .map(|col| {
                let x = lattice.origin.0 + col as f64 * lattice.du.0;
                (0..k)
                    .filter_map(|sx| inside(x + lattice.offsets[sx].0, g.width()))
                    .collect()
            })
            .collect();
        let mut reduced: Vec<Option<Vec<CellState>>> = vec![None; g.height()];
        for row in rows {
            let y = lattice.origin.1 + row as f64 * lattice.dv.1;
            let source_rows: Vec<usize> = (0..k)
                .filter_map(|sy| inside(y + lattice.offsets[sy * k].1, g.height()))
                .collect();
            if source_rows.is_empty() {
                continue;
            }
            for &sr in &source_rows {
                reduced[sr].get_or_insert_with(|| {
                    let line = &source[sr * g.width()..(sr + 1) * g.width()];
                    col_looks
                        .iter()
                        .map(|looks| {
                            looks
                                .iter()
                                .fold(CellState::Unknown, |s, &c| max_rule(s, line[c]))
                        })
                        .collect()
                });
            }
            let line = &mut out[row * target.width()..(row + 1) * target.width()];
            for (i, col) in cols.clone().enumerate() {
                if col_looks[i].is_empty() {
                    continue;
                }
                line[col] = source_rows.iter().fold(CellState::Unknown, |s, &sr| {
                    max_rule(s, reduced[sr].as_ref().expect("reduced above")[i])
                });
            }
        }
    }

    /// Calls `f(target cell index, source indices of its looks)` for every cell of `target` that
    /// has at least one look inside the source (the looks of [`Self::look_up`]), in row-major
    /// order.
    ///
    /// The map from target cell coordinates to source cell coordinates is affine, so it is
    /// evaluated once and then stepped, and only the rows and columns that the source's footprint
    /// covers are visited: no per-look pose algebra (scoring a 3329 × 2177 global map looks up 29
    /// million points; a robot's map fills a fraction of the global one).
    pub fn for_each_cell(&self, target: &GridGeometry, f: impl FnMut(usize, &[usize])) {
        self.for_each_look(target, &Lattice::new(self, target), f);
    }

    fn for_each_look(
        &self,
        target: &GridGeometry,
        lattice: &Lattice,
        mut f: impl FnMut(usize, &[usize]),
    ) {
        let g = self.grid.geometry();
        let Lattice {
            origin, du, dv, k, ..
        } = *lattice;
        let (w, h) = (g.width() as f64, g.height() as f64);
        let (cols, rows) = self.footprint(target);
        let mut looks = Vec::with_capacity(k * k);
        for row in rows {
            let r = row as f64;
            let (rx, ry) = (origin.0 + r * dv.0, origin.1 + r * dv.1);
            for col in cols.clone() {
                let c = col as f64;
                let (x, y) = (rx + c * du.0, ry + c * du.1);
                looks.clear();
                for &(ox, oy) in &lattice.offsets {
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

/// The affine map from target cell coordinates to source cell coordinates, evaluated once: where
/// target cell (0, 0) lands, the steps of one target column and one target row, and the offsets
/// of a cell's k × k looks.
struct Lattice {
    origin: (f64, f64),
    du: (f64, f64),
    dv: (f64, f64),
    k: usize,
    /// Row-major over the looks: look (sx, sy) is `offsets[sy * k + sx]`.
    offsets: Vec<(f64, f64)>,
}

impl Lattice {
    fn new(placed: &PlacedGrid, target: &GridGeometry) -> Self {
        let k = placed.looks_per_axis(target);
        let g = placed.grid.geometry();
        let to_source = placed.pose.inverse();
        let at = |u: f64, v: f64| -> (f64, f64) {
            g.to_cell_coords(&(to_source * target.from_cell_coords(u, v)))
        };
        let origin = at(0.0, 0.0);
        let (a, b) = (at(1.0, 0.0), at(0.0, 1.0));
        let du = (a.0 - origin.0, a.1 - origin.1);
        let dv = (b.0 - origin.0, b.1 - origin.1);
        let offsets = (0..k * k)
            .map(|i| {
                let (sx, sy) = ((i % k) as f64 + 0.5, (i / k) as f64 + 0.5);
                let (u, v) = (sx / k as f64, sy / k as f64);
                (u * du.0 + v * dv.0, u * du.1 + v * dv.1)
            })
            .collect();
        Self {
            origin,
            du,
            dv,
            k,
            offsets,
        }
    }

    /// Whether a target column moves the looks along source columns only and a target row along
    /// source rows only, exactly (no rotation anywhere): then a look's source column depends on
    /// its target column alone, and its row on its target row alone.
    fn is_separable(&self) -> bool {
        self.du.1 == 0.0 && self.dv.0 == 0.0
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::pose::pose;
    use rand::{RngExt, SeedableRng};

    /// A grid of `g` whose cells are unknown, free or occupied at random.
    fn random_grid(rng: &mut rand_chacha::ChaCha8Rng, g: GridGeometry) -> OccupancyGrid {
        let states: Vec<CellState> = (0..g.len())
            .map(|_| match rng.random_range(0..3) {
                0 => CellState::Unknown,
                1 => CellState::Free,
                _ => CellState::Occupied,
            })
            .collect();
        OccupancyGrid::from_states(g, &states)
    }

    #[test]
    fn stepped_states_equal_the_looks_one_by_one() {
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(3);
        for case in 0..20 {
            let g = GridGeometry::new(0.05, pose(-1.0, 0.5, 0.3), 37, 23).unwrap();
            let grid = random_grid(&mut rng, g);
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

    #[test]
    fn unrotated_states_equal_the_general_rule_exactly() {
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(11);
        for case in 0..24 {
            let res = [0.02, 0.04, 0.05][case % 3];
            let g = GridGeometry::new(
                res,
                pose(
                    rng.random_range(-1.0..1.0),
                    rng.random_range(-1.0..1.0),
                    0.0,
                ),
                rng.random_range(20..60),
                rng.random_range(20..60),
            )
            .unwrap();
            let grid = random_grid(&mut rng, g);
            let placed = PlacedGrid {
                grid: &grid,
                pose: pose(
                    rng.random_range(-0.5..0.5),
                    rng.random_range(-0.5..0.5),
                    0.0,
                ),
            };
            let target_res = [0.01, 0.05, 0.1, 0.125, 0.25][case % 5];
            let target = GridGeometry::new(
                target_res,
                pose(
                    rng.random_range(-2.0..0.0),
                    rng.random_range(-2.0..0.0),
                    0.0,
                ),
                (3.5 / target_res) as usize,
                (3.0 / target_res) as usize,
            )
            .unwrap();
            let mut general = vec![CellState::Unknown; target.len()];
            placed.for_each_cell(&target, |cell, looks| {
                general[cell] = looks
                    .iter()
                    .fold(CellState::Unknown, |s, &i| max_rule(s, grid.state(i)));
            });
            assert!(Lattice::new(&placed, &target).is_separable());
            assert_eq!(placed.states_on(&target), general, "case {case}");
        }
    }
}
