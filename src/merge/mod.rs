//! Map merging: scoring a relative pose between two grids, and fusing aligned grids into one.
//! (Alignment — finding the candidate poses — grows here next; see issue 4.)

pub mod acceptance;
pub mod fuse;

pub use crate::grid::resample::PlacedGrid;
pub use acceptance::{Agreement, agreement};
pub use fuse::{FusionRule, fuse};
