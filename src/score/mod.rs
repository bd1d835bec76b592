//! Scoring a map against the ground truth. (The `mrmap score` command and the pictures grow here
//! next; see issue 5.)

pub mod metrics;

pub use metrics::{MapScore, score_map};
