//! File formats and output handling.

pub mod atomic;
pub mod carmen;
pub mod limits;
pub mod scan_log;
pub mod trajectory_csv;
