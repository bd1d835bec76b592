//! mrmap: multi-robot mapping research — a Stage-like 2D simulator, per-robot grid SLAM, map
//! exchange and merging, and scoring against the ground truth.
//!
//! Data flows one way: [`scenario`] → [`world`] (truth) → [`sim`] (scans, odometry) → SLAM →
//! exchange → merge → score → report. See `docs/ARCHITECTURE.md`.
#![warn(missing_docs)]

pub mod error;
pub mod evaluate;
pub mod exchange;
#[doc(hidden)]
pub mod fuzzing;
pub mod grid;
pub mod io;
pub mod live;
pub mod memory;
pub mod merge;
pub mod numeric;
pub mod parallel;
pub mod pictures;
pub mod pose;
pub mod replay;
pub mod robot;
pub mod ros2;
pub mod run;
pub mod scenario;
pub mod score;
pub mod sensing;
pub mod sim;
pub mod slam;
pub mod spatial;
#[cfg(feature = "viewer")]
pub mod view;
pub mod world;

pub use error::{Error, Result};
