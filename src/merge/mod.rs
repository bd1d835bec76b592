//! Map merging: aligning grids without knowing the robots' poses, verifying the transforms on the
//! maps themselves, and fusing aligned grids into one.

pub mod acceptance;
pub mod align;
pub mod fuse;
pub mod hough;

pub use crate::grid::resample::PlacedGrid;
pub use acceptance::{Agreement, agreement};
pub use align::{AlignOptions, AlignStatus, Alignment, Hypothesis, align};
pub use fuse::{FusionRule, fuse};
pub mod command;
pub mod evaluation;
pub mod multi;
pub mod temporal;
pub mod verify;
