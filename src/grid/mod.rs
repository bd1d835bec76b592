//! The grid core shared by every part of mrmap: geometry, occupancy grids, map_server I/O and
//! distance transforms.

pub mod distance;
pub mod geometry;
pub mod map_server;
pub mod occupancy;
pub mod resample;

pub use geometry::GridGeometry;
pub use map_server::{MapMode, MapServerMap};
pub use occupancy::{CellState, FusionRule, OccupancyGrid, Thresholds};
