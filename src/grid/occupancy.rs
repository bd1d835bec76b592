//! The occupancy grid: log-odds per cell, with a ternary view (free / occupied / unknown).

use super::GridGeometry;

/// How overlapping cells of several maps combine into one (`merge::fuse` applies it).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum FusionRule {
    /// occupancy_grid_utils / m-explore: occupied over free over unknown.
    Max,
    /// Bayesian: the inputs' log-odds add up (independent evidence).
    LogOdds,
}

/// What a cell is believed to be, ordered by how strongly: unknown, free, occupied (the max rule
/// of resampling and fusion is the maximum).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, PartialOrd, Ord)]
pub enum CellState {
    /// No information, or not enough to decide.
    Unknown,
    /// Believed free.
    Free,
    /// Believed occupied.
    Occupied,
}

/// Log-odds of a probability.
pub fn log_odds(p: f64) -> f32 {
    (p / (1.0 - p)).ln() as f32
}

/// Probability of a log-odds value.
pub fn probability(l: f32) -> f64 {
    1.0 - 1.0 / (1.0 + (l as f64).exp())
}

/// Where the ternary view draws its lines, as log-odds. A cell with log-odds exactly 0 was never
/// observed (or perfectly undecided) and is always unknown.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Thresholds {
    /// A cell is occupied above this log-odds.
    pub occupied: f32,
    /// A cell is free below this log-odds.
    pub free: f32,
}

impl Default for Thresholds {
    /// The ROS map_server defaults: occupied above p = 0.65, free below p = 0.196.
    fn default() -> Self {
        Self {
            occupied: log_odds(0.65),
            free: log_odds(0.196),
        }
    }
}

impl Thresholds {
    /// The ternary state of a log-odds value.
    pub fn classify(&self, l: f32) -> CellState {
        if l > self.occupied {
            CellState::Occupied
        } else if l < self.free {
            CellState::Free
        } else {
            CellState::Unknown
        }
    }
}

/// A log-odds occupancy grid.
#[derive(Debug, Clone, PartialEq)]
pub struct OccupancyGrid {
    geometry: GridGeometry,
    log_odds: Vec<f32>,
    thresholds: Thresholds,
}

/// Log-odds stored for a cell read as certainly occupied / free from a ternary source.
pub const CERTAIN_LOG_ODDS: f32 = 4.0;

impl OccupancyGrid {
    /// An all-unknown grid.
    pub fn new(geometry: GridGeometry) -> Self {
        let n = geometry.len();
        Self {
            geometry,
            log_odds: vec![0.0; n],
            thresholds: Thresholds::default(),
        }
    }

    /// A grid from ternary states (row-major, row 0 at the bottom).
    pub fn from_states(geometry: GridGeometry, states: &[CellState]) -> Self {
        assert_eq!(states.len(), geometry.len(), "one state per cell");
        let log_odds = states
            .iter()
            .map(|s| match s {
                CellState::Unknown => 0.0,
                CellState::Free => -CERTAIN_LOG_ODDS,
                CellState::Occupied => CERTAIN_LOG_ODDS,
            })
            .collect();
        Self {
            geometry,
            log_odds,
            thresholds: Thresholds::default(),
        }
    }

    /// The grid's geometry.
    pub fn geometry(&self) -> &GridGeometry {
        &self.geometry
    }
    /// Log-odds per cell.
    pub fn log_odds(&self) -> &[f32] {
        &self.log_odds
    }
    /// Mutable log-odds per cell.
    pub fn log_odds_mut(&mut self) -> &mut [f32] {
        &mut self.log_odds
    }
    /// The thresholds of the ternary view.
    pub fn thresholds(&self) -> Thresholds {
        self.thresholds
    }
    /// Sets the thresholds of the ternary view.
    pub fn set_thresholds(&mut self, thresholds: Thresholds) {
        self.thresholds = thresholds;
    }
    /// Ternary state of the cell at a flat index.
    pub fn state(&self, index: usize) -> CellState {
        self.thresholds.classify(self.log_odds[index])
    }
    /// The bounding box (col0, row0, col1, row1, inclusive) of the known cells grown by `margin`
    /// cells and kept inside the grid; `None` when nothing is known.
    pub fn known_bounds(&self, margin: usize) -> Option<(usize, usize, usize, usize)> {
        let g = &self.geometry;
        let (mut c0, mut r0, mut c1, mut r1) = (usize::MAX, usize::MAX, 0, 0);
        for (i, &l) in self.log_odds.iter().enumerate() {
            if self.thresholds.classify(l) != CellState::Unknown {
                let (c, r) = g.col_row(i);
                (c0, r0, c1, r1) = (c0.min(c), r0.min(r), c1.max(c), r1.max(r));
            }
        }
        (c0 != usize::MAX).then(|| {
            (
                c0.saturating_sub(margin),
                r0.saturating_sub(margin),
                (c1 + margin).min(g.width() - 1),
                (r1 + margin).min(g.height() - 1),
            )
        })
    }

    /// The geometry of the cells from (c0, r0) to (c1, r1) inclusive, in the same frame.
    pub fn sub_geometry(&self, (c0, r0, c1, r1): (usize, usize, usize, usize)) -> GridGeometry {
        let g = &self.geometry;
        let corner = g.origin()
            * nalgebra::Point2::new(c0 as f64 * g.resolution(), r0 as f64 * g.resolution());
        GridGeometry::new(
            g.resolution(),
            crate::pose::pose(corner.x, corner.y, g.origin_yaw()),
            c1 - c0 + 1,
            r1 - r0 + 1,
        )
        .expect("a part of a valid grid")
    }

    /// The known part of the grid with a margin of `margin` cells, cell for cell (itself when
    /// nothing is known): preallocated maps that are mostly unexplored become small.
    pub fn cropped(&self, margin: usize) -> OccupancyGrid {
        let Some(b) = self.known_bounds(margin) else {
            return self.clone();
        };
        let geometry = self.sub_geometry(b);
        let (c0, r0, c1, r1) = b;
        let w = self.geometry.width();
        let mut log_odds = Vec::with_capacity(geometry.len());
        for r in r0..=r1 {
            log_odds.extend_from_slice(&self.log_odds[r * w + c0..=r * w + c1]);
        }
        OccupancyGrid {
            geometry,
            log_odds,
            thresholds: self.thresholds,
        }
    }

    /// Ternary state of every cell.
    pub fn states(&self) -> Vec<CellState> {
        self.log_odds
            .iter()
            .map(|&l| self.thresholds.classify(l))
            .collect()
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::pose::pose;

    #[test]
    fn ternary_view_follows_thresholds() {
        let g = GridGeometry::new(0.1, pose(0.0, 0.0, 0.0), 3, 1).unwrap();
        let grid = OccupancyGrid::from_states(
            g,
            &[CellState::Free, CellState::Unknown, CellState::Occupied],
        );
        assert_eq!(
            grid.states(),
            vec![CellState::Free, CellState::Unknown, CellState::Occupied]
        );
        let t = Thresholds::default();
        assert_eq!(t.classify(log_odds(0.66)), CellState::Occupied);
        assert_eq!(t.classify(log_odds(0.64)), CellState::Unknown);
        assert_eq!(t.classify(log_odds(0.19)), CellState::Free);
        assert!((probability(log_odds(0.3)) - 0.3).abs() < 1e-6);
    }

    #[test]
    fn cropping_keeps_the_known_cells_where_they_were() {
        let g = GridGeometry::new(0.5, pose(1.0, 2.0, 0.3), 10, 8).unwrap();
        let mut grid = OccupancyGrid::new(g);
        grid.log_odds_mut()[g.index(3, 2)] = 2.0;
        grid.log_odds_mut()[g.index(6, 5)] = -2.0;
        let c = grid.cropped(1);
        assert_eq!((c.geometry().width(), c.geometry().height()), (6, 6));
        for (col, row) in [(3, 2), (6, 5)] {
            let world = g.from_cell_coords(col as f64 + 0.5, row as f64 + 0.5);
            let (cc, cr) = c.geometry().cell_of(&world).unwrap();
            assert_eq!(
                c.state(c.geometry().index(cc, cr)),
                grid.state(g.index(col, row))
            );
        }
        let known = |m: &OccupancyGrid| {
            m.states()
                .iter()
                .filter(|s| **s != CellState::Unknown)
                .count()
        };
        assert_eq!(known(&c), 2);
        // Nothing known: the grid as it is.
        assert_eq!(OccupancyGrid::new(g).cropped(1).geometry().width(), 10);
    }
}
