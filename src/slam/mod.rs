//! Per-robot grid SLAM: beam insertion into a log-odds grid, a likelihood field of the map, a
//! correlative scan matcher with branch and bound (Olson 2009) and a Gauss–Newton refinement
//! (as Hector SLAM), put together by [`GridSlam`]. Replaying a log through it (`mrmap slam`) is `crate::replay`, above.

pub mod correlative;
pub mod field;
pub mod gauss_newton;
pub mod grid_slam;
pub mod insert;
pub mod loop_closure;
pub mod pose_graph;
pub mod shifted_sum;

pub use grid_slam::{
    BeamLayout, GridSlam, MapSize, OdometryUncertainty, SlamOptions, TrajectoryPoint,
};
