//! Benchmarks that drive several layers at once (SLAM, then the merge engine), above them all.

pub mod log_pieces;
