//! Benchmarks that drive several layers at once (the simulator or a log, SLAM, then the merge
//! engine), above them all.

pub mod floorplan_tours;
pub mod log_pieces;
pub mod pictures;
pub mod saved_cases;
pub mod wall_icp;
