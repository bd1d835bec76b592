//! Scoring against the ground truth: map metrics and trajectory metrics.

pub mod metrics;
pub mod trajectory;

pub use metrics::{MapScore, score_map};
pub use trajectory::{
    AbsoluteError, RelativeError, absolute_error, aligned_absolute_error, relative_error,
    transform_error,
};
pub mod command;
