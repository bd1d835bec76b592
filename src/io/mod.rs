//! File formats and output handling.

pub mod atomic;
pub mod scan_log;
