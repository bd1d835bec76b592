//! Beam insertion into a log-odds grid: cells a beam crosses get a miss, the cell it ends in a hit.
//!
//! Within one scan each cell is updated at most once, and a hit wins over a miss (the rule of
//! Cartographer's range-data inserter): a wall cell grazed by a neighbouring beam stays a wall.
//! The traversal is exact (Amanatides & Woo 1987), so no cell a beam crosses is skipped.

use crate::grid::OccupancyGrid;
use crate::grid::occupancy::log_odds;
use crate::pose::Pose2;
use nalgebra::Point2;

/// How beams change the map.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct InsertOptions {
    /// Probability that a cell holding a beam's end is occupied. Default 0.7.
    pub hit_probability: f64,
    /// Probability that a cell a beam crosses is occupied. Default 0.4.
    pub miss_probability: f64,
    /// Log-odds are clamped to ±this, so a cell can change its mind (default 5, p ≈ 0.993).
    pub clamp: f32,
    /// Beams with no return clear space up to this range (m); 0 leaves them out. Default 4 m.
    pub no_return_clear_range: f64,
}

impl Default for InsertOptions {
    fn default() -> Self {
        Self {
            hit_probability: 0.7,
            miss_probability: 0.45,
            clamp: 5.0,
            no_return_clear_range: 4.0,
        }
    }
}

/// One beam, already in the map frame.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Beam {
    /// The end point (m, map frame).
    pub end: Point2<f64>,
    /// Whether the end is a return (a hit) or only the end of the cleared stretch.
    pub hit: bool,
}

impl Beam {
    /// The beam of a frame placed at `at` (a scan's own beams, at the scan's pose).
    pub fn placed(&self, at: &Pose2) -> Beam {
        Beam {
            end: at * self.end,
            hit: self.hit,
        }
    }
}

/// Inserts scans; keeps the per-cell marks that make "once per scan, hit wins" cheap.
#[derive(Debug, Clone)]
pub struct ScanInserter {
    options: InsertOptions,
    hit: f32,
    miss: f32,
    /// Per cell: the last scan that touched it, times two, plus one if that touch was a hit.
    marks: Vec<u32>,
    scan: u32,
}

impl ScanInserter {
    /// An inserter with `options`.
    pub fn new(options: InsertOptions) -> Self {
        Self {
            options,
            hit: log_odds(options.hit_probability),
            miss: log_odds(options.miss_probability),
            marks: Vec::new(),
            scan: 0,
        }
    }

    /// The options.
    pub fn options(&self) -> &InsertOptions {
        &self.options
    }

    /// Inserts beams cast from `origin` (map frame) into `grid`. Beams that leave the grid are
    /// clipped; callers that grow the map do so before inserting. Returns the indices of the cells
    /// that received a hit.
    pub fn insert(
        &mut self,
        grid: &mut OccupancyGrid,
        origin: Point2<f64>,
        beams: &[Beam],
        hits_out: &mut Vec<usize>,
    ) {
        // Another grid, or this one grown: the marks left in the buffer, wherever they now fall,
        // are of earlier scans and below this scan's, so the buffer is only resized, not zeroed
        // (zeroing a local map's buffer at each growth was 2 % of Acapulco's time).
        self.marks.resize(grid.geometry().len(), 0);
        self.scan += 1;
        if self.scan >= u32::MAX / 2 {
            self.marks.fill(0);
            self.scan = 1;
        }
        let hit_mark = self.scan * 2 + 1;
        let miss_mark = self.scan * 2;
        let geometry = *grid.geometry();
        let clamp = self.options.clamp;
        hits_out.clear();
        let cells = grid.log_odds_mut();
        for beam in beams.iter().filter(|b| b.hit) {
            if let Some((c, r)) = geometry.cell_of(&beam.end) {
                let i = geometry.index(c, r);
                if self.marks[i] != hit_mark {
                    self.marks[i] = hit_mark;
                    cells[i] = (cells[i] + self.hit).min(clamp);
                    hits_out.push(i);
                }
            }
        }
        let (ox, oy) = geometry.to_cell_coords(&origin);
        for beam in beams {
            let (ex, ey) = geometry.to_cell_coords(&beam.end);
            let marks = &mut self.marks;
            let miss = self.miss;
            traverse(
                ox,
                oy,
                ex,
                ey,
                geometry.width(),
                geometry.height(),
                |c, r| {
                    let i = r * geometry.width() + c;
                    if marks[i] < miss_mark {
                        marks[i] = miss_mark;
                        cells[i] = (cells[i] + miss).max(-clamp);
                    }
                },
            );
        }
    }
}

/// Visits the cells the segment from (x0, y0) to (x1, y1) (cell coordinates) crosses, except the
/// cell holding the end, clipped to a `width` × `height` grid.
fn traverse(
    x0: f64,
    y0: f64,
    x1: f64,
    y1: f64,
    width: usize,
    height: usize,
    mut visit: impl FnMut(usize, usize),
) {
    let (dx, dy) = (x1 - x0, y1 - y0);
    let (mut cx, mut cy) = (x0.floor() as i64, y0.floor() as i64);
    let (end_x, end_y) = (x1.floor() as i64, y1.floor() as i64);
    let step_x: i64 = if dx > 0.0 { 1 } else { -1 };
    let step_y: i64 = if dy > 0.0 { 1 } else { -1 };
    let delta_x = if dx != 0.0 {
        (1.0 / dx).abs()
    } else {
        f64::INFINITY
    };
    let delta_y = if dy != 0.0 {
        (1.0 / dy).abs()
    } else {
        f64::INFINITY
    };
    let mut t_x = if dx > 0.0 {
        (cx as f64 + 1.0 - x0) * delta_x
    } else if dx < 0.0 {
        (x0 - cx as f64) * delta_x
    } else {
        f64::INFINITY
    };
    let mut t_y = if dy > 0.0 {
        (cy as f64 + 1.0 - y0) * delta_y
    } else if dy < 0.0 {
        (y0 - cy as f64) * delta_y
    } else {
        f64::INFINITY
    };
    let steps = (end_x - cx).abs() + (end_y - cy).abs();
    let (w, h) = (width as i64, height as i64);
    for _ in 0..steps {
        if cx >= 0 && cy >= 0 && cx < w && cy < h {
            visit(cx as usize, cy as usize);
        }
        if t_x < t_y {
            t_x += delta_x;
            cx += step_x;
        } else {
            t_y += delta_y;
            cy += step_y;
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::grid::{CellState, GridGeometry};
    use crate::pose::pose;

    fn grid(w: usize, h: usize) -> OccupancyGrid {
        OccupancyGrid::new(GridGeometry::new(0.1, pose(0.0, 0.0, 0.0), w, h).unwrap())
    }

    #[test]
    fn a_beam_clears_every_crossed_cell_and_marks_its_end() {
        let mut g = grid(20, 20);
        let mut ins = ScanInserter::new(InsertOptions::default());
        let mut hits = Vec::new();
        let beam = Beam {
            end: Point2::new(1.55, 0.95),
            hit: true,
        };
        for _ in 0..10 {
            ins.insert(&mut g, Point2::new(0.05, 0.05), &[beam], &mut hits);
        }
        let geo = *g.geometry();
        assert_eq!(hits, vec![geo.index(15, 9)]);
        assert_eq!(g.state(geo.index(15, 9)), CellState::Occupied);
        // The line from cell (0,0) to (15,9) crosses 15 + 9 cell borders: 24 free cells.
        let free = g.states().iter().filter(|s| **s == CellState::Free).count();
        assert_eq!(free, 24);
        assert_eq!(g.state(geo.index(0, 0)), CellState::Free);
    }

    #[test]
    fn within_a_scan_a_hit_wins_over_a_miss_and_each_cell_counts_once() {
        let mut g = grid(20, 20);
        let mut ins = ScanInserter::new(InsertOptions::default());
        let mut hits = Vec::new();
        let wall = Point2::new(1.05, 1.05);
        // One beam ends in the cell, another passes through it, a third passes through twice over.
        let beams = [
            Beam {
                end: wall,
                hit: true,
            },
            Beam {
                end: Point2::new(1.75, 1.75),
                hit: true,
            },
            Beam {
                end: Point2::new(1.85, 1.85),
                hit: true,
            },
        ];
        ins.insert(&mut g, Point2::new(0.05, 0.05), &beams, &mut hits);
        let geo = *g.geometry();
        let hit = log_odds(0.7);
        assert_eq!(g.log_odds()[geo.index(10, 10)], hit);
        // A cell crossed by all three beams received one miss.
        assert_eq!(g.log_odds()[geo.index(5, 5)], log_odds(0.45));
    }

    #[test]
    fn no_return_beams_clear_but_mark_nothing() {
        let mut g = grid(20, 20);
        let mut ins = ScanInserter::new(InsertOptions::default());
        let mut hits = Vec::new();
        let beam = Beam {
            end: Point2::new(1.05, 0.05),
            hit: false,
        };
        ins.insert(&mut g, Point2::new(0.05, 0.05), &[beam], &mut hits);
        assert!(hits.is_empty());
        assert!(g.log_odds().iter().all(|l| *l <= 0.0));
        assert_eq!(g.log_odds().iter().filter(|l| **l < 0.0).count(), 10);
    }

    #[test]
    fn beams_leaving_the_grid_are_clipped() {
        let mut g = grid(10, 10);
        let mut ins = ScanInserter::new(InsertOptions::default());
        let mut hits = Vec::new();
        let beam = Beam {
            end: Point2::new(5.0, -3.0),
            hit: true,
        };
        ins.insert(&mut g, Point2::new(0.55, 0.55), &[beam], &mut hits);
        assert!(hits.is_empty());
        assert!(g.log_odds().iter().any(|l| *l < 0.0));
    }

    #[test]
    fn traversal_matches_dense_sampling_on_random_segments() {
        use rand::{RngExt, SeedableRng};
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(7);
        for _ in 0..300 {
            let p: [f64; 4] = std::array::from_fn(|_| rng.random_range(0.0..30.0));
            let mut visited = std::collections::BTreeSet::new();
            traverse(p[0], p[1], p[2], p[3], 30, 30, |c, r| {
                visited.insert((c, r));
            });
            // Every cell a dense sampling of the segment finds (away from cell corners) is visited.
            let end = (p[2].floor() as usize, p[3].floor() as usize);
            for k in 0..20_000 {
                let t = k as f64 / 20_000.0;
                let (x, y) = (p[0] + t * (p[2] - p[0]), p[1] + t * (p[3] - p[1]));
                let near_border = (x - x.round()).abs() < 1e-3 || (y - y.round()).abs() < 1e-3;
                let cell = (x.floor() as usize, y.floor() as usize);
                if !near_border && cell != end {
                    assert!(visited.contains(&cell), "{cell:?} missed on {p:?}");
                }
            }
            assert!(!visited.contains(&end));
        }
    }
}
