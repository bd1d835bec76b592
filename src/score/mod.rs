//! Scoring against the ground truth: map metrics and trajectory metrics; and a trajectory's
//! agreement with itself where no truth is known.

pub mod consistency;
pub mod metrics;
pub mod trajectory;

pub use consistency::{
    Consistency, ConsistencyOptions, NeighbourFit, NeighbourOptions, cross_pass_consistency,
    neighbour_fit, summarise_neighbour_fit,
};
pub use metrics::{MapScore, score_map};
pub use trajectory::{
    AbsoluteError, RelativeError, absolute_error, aligned_absolute_error, relative_error,
    transform_error,
};
pub mod command;
