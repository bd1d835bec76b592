//! A spatial index of points for searches within a fixed radius: the nearest point (of those
//! whose tag counts) and the points within a radius. The trajectory figures
//! ([`crate::score::consistency`]) look up each return's nearest return of another pass or
//! another scan; the benchmarks' truth refinement ([`crate::evaluate::wall_icp`]) each wall
//! cell's nearest wall cell of the other map and its own neighbours.

use nalgebra::Point2;

/// Cells of this many a radius a side: the nearest other pass's return is usually a centimetre
/// or two away, and the search stops at the first ring of cells farther than that. With cells
/// of one radius and their eight neighbours all searched, it was 13 % of `mrmap slam`'s
/// instructions on Intel, whose walls are seen again and again.
const CELLS_PER_RADIUS: usize = 4;
/// Cells at most in the grid, about (a log that spans kilometres gets coarser cells).
const MAX_CELLS: usize = 1 << 22;

/// Points sorted into square cells over their bounding box (compressed rows: the points of cell
/// c are `order[start[c]..start[c + 1]]`, indices into the list the cells were made of, which
/// every search is given again with what each point carries).
pub struct PointCells {
    radius: f64,
    side: f64,
    /// Cells the radius spans: the rings searched at most.
    reach: i64,
    origin: (f64, f64),
    width: i64,
    height: i64,
    start: Vec<u32>,
    order: Vec<u32>,
}

impl PointCells {
    /// The cells of `placed`, for searches within `radius` at most.
    pub fn new<K>(placed: &[(Point2<f64>, K)], radius: f64) -> Self {
        let (mut lo, mut hi) = (
            (f64::INFINITY, f64::INFINITY),
            (f64::NEG_INFINITY, f64::NEG_INFINITY),
        );
        for (p, _) in placed {
            lo = (lo.0.min(p.x), lo.1.min(p.y));
            hi = (hi.0.max(p.x), hi.1.max(p.y));
        }
        if placed.is_empty() {
            (lo, hi) = ((0.0, 0.0), (0.0, 0.0));
        }
        let (span_x, span_y) = (hi.0 - lo.0, hi.1 - lo.1);
        let side =
            (radius / CELLS_PER_RADIUS as f64).max((span_x * span_y / MAX_CELLS as f64).sqrt());
        let width = (span_x / side).floor() as usize + 1;
        let height = (span_y / side).floor() as usize + 1;
        // Every return within the radius lies within this many cells on each axis.
        let reach = ((radius / side).ceil() as i64).max(1);
        let mut grid = Self {
            radius,
            side,
            reach,
            origin: lo,
            width: width as i64,
            height: height as i64,
            start: vec![0; width * height + 1],
            order: vec![0; placed.len()],
        };
        let cells: Vec<usize> = placed
            .iter()
            .map(|(p, _)| {
                let (c, r) = grid.cell_of(p);
                (r * grid.width + c) as usize
            })
            .collect();
        for &c in &cells {
            grid.start[c + 1] += 1;
        }
        for c in 0..width * height {
            grid.start[c + 1] += grid.start[c];
        }
        let mut next = grid.start.clone();
        for (i, &c) in cells.iter().enumerate() {
            grid.order[next[c] as usize] = i as u32;
            next[c] += 1;
        }
        grid
    }

    /// The cell (column, row) holding `p`; the bounding box's far edges fall in the last cells.
    fn cell_of(&self, p: &Point2<f64>) -> (i64, i64) {
        let col = ((p.x - self.origin.0) / self.side).floor() as i64;
        let row = ((p.y - self.origin.1) / self.side).floor() as i64;
        (col.min(self.width - 1), row.min(self.height - 1))
    }

    /// The index and distance of the point of `placed` (the list the cells were made of) nearest
    /// `p` among those whose tag `counts`, when one lies nearer than `within` (at most the
    /// cells' radius); the first found among equals. Rings of cells are searched outwards until
    /// the next ring lies no nearer than the best so far: the points it leaves could not have
    /// lowered the minimum.
    pub fn nearest<K: Copy>(
        &self,
        placed: &[(Point2<f64>, K)],
        p: Point2<f64>,
        within: f64,
        counts: impl Fn(K) -> bool,
    ) -> Option<(usize, f64)> {
        debug_assert!(
            within <= self.radius,
            "{within} beyond the cells' {}",
            self.radius
        );
        let (col, row) = self.cell_of(&p);
        let mut best: Option<(usize, f64)> = None;
        let mut bound = within;
        for ring in 0..=self.reach {
            // A point in ring k lies at least k − 1 cells from p, which lies in ring 0's cell.
            if ring > 0 && (ring - 1) as f64 * self.side >= bound {
                break;
            }
            for j in self.ring(col, row, ring) {
                let (q, u) = &placed[j];
                if counts(*u) {
                    let d = (p - q).norm();
                    if d < bound {
                        (best, bound) = (Some((j, d)), d);
                    }
                }
            }
        }
        best
    }

    /// The indices of the points of `placed` within `radius` (at most the cells' radius) of `p`.
    pub fn within<'a, K>(
        &'a self,
        placed: &'a [(Point2<f64>, K)],
        p: Point2<f64>,
        radius: f64,
    ) -> impl Iterator<Item = usize> + 'a {
        debug_assert!(
            radius <= self.radius,
            "{radius} beyond the cells' {}",
            self.radius
        );
        let (col, row) = self.cell_of(&p);
        (0..=self.reach)
            .flat_map(move |ring| self.ring(col, row, ring))
            .filter(move |&j| (p - placed[j].0).norm() <= radius)
    }

    /// The indices of the points in the cells of ring `ring` about cell (`col`, `row`): the
    /// square of cells `ring` away on either axis, its edge only.
    fn ring(&self, col: i64, row: i64, ring: i64) -> impl Iterator<Item = usize> + '_ {
        ((row - ring).max(0)..=(row + ring).min(self.height - 1)).flat_map(move |r| {
            let edge = r == row - ring || r == row + ring;
            let step = if edge { 1 } else { (2 * ring).max(1) as usize };
            ((col - ring)..=(col + ring))
                .step_by(step)
                .filter(move |c| (0..self.width).contains(c))
                .flat_map(move |c| {
                    let cell = (r * self.width + c) as usize;
                    self.order[self.start[cell] as usize..self.start[cell + 1] as usize]
                        .iter()
                        .map(|&j| j as usize)
                })
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::{RngExt, SeedableRng};

    #[test]
    fn the_cell_search_finds_every_nearest_return_that_a_search_of_all_pairs_finds() {
        // Clusters of returns (walls seen from several passes) and scattered ones, over spans
        // from a room to one wide enough (20 km) that the grid has to take cells larger than
        // the radius.
        for (seed, span) in [(1, 4.0), (2, 40.0), (3, 0.0), (4, 2.0e4), (5, 1.0)] {
            let mut rng = rand::rngs::StdRng::seed_from_u64(seed);
            let mut placed = Vec::new();
            for _ in 0..60 {
                let centre =
                    Point2::new(rng.random_range(0.0..=span), rng.random_range(0.0..=span));
                for _ in 0..rng.random_range(1..40) {
                    let p = centre
                        + nalgebra::Vector2::new(
                            rng.random_range(-0.3..0.3),
                            rng.random_range(-0.3..0.3),
                        );
                    placed.push((p, rng.random_range(0.0..100.0)));
                }
            }
            let radius = 0.25;
            let counts = |t: f64, u: f64| (t - u).abs() >= 30.0;
            let grid = PointCells::new(&placed, radius);
            for &(p, t) in &placed {
                let all_pairs = placed
                    .iter()
                    .filter(|(_, u)| counts(t, *u))
                    .map(|(q, _)| (p - q).norm())
                    .fold(radius, f64::min);
                let found = grid.nearest(&placed, p, radius, |u| counts(t, u));
                assert_eq!(found.map_or(radius, |(_, d)| d), all_pairs, "seed {seed}");
                if let Some((j, d)) = found {
                    assert_eq!((p - placed[j].0).norm(), d, "seed {seed}");
                }
                // Those within the radius, as a search of all pairs finds them.
                let mut near: Vec<usize> = grid.within(&placed, p, radius).collect();
                near.sort_unstable();
                let all: Vec<usize> = (0..placed.len())
                    .filter(|&j| (p - placed[j].0).norm() <= radius)
                    .collect();
                assert_eq!(near, all, "seed {seed}");
            }
        }
    }
}
