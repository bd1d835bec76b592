//! The simulator: physics bodies, differential drive, teleop scripts, lidars and odometry.
//! It owns the truth; robots receive only [`ScanReading`]s (ranges and noisy odometry).

pub mod bodies;
pub mod drive;
pub mod fiducial;
pub mod lidar;
pub mod odometry;
pub mod physics;
pub mod simulation;
pub mod wander;

pub use fiducial::Detection;
pub use simulation::{ScanReading, Simulation};

use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;

/// Which random source of a robot.
#[derive(Debug, Clone, Copy)]
pub(crate) enum Stream {
    Lidar = 1,
    Odometry = 2,
    Fiducial = 3,
    Wander = 4,
}

/// A random generator for one source of one robot, derived from the scenario's seed, so that adding
/// a robot or a sensor never changes the numbers another one draws.
pub(crate) fn rng_for(seed: u64, robot: usize, stream: Stream) -> ChaCha8Rng {
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    rng.set_stream(((robot as u64) << 8) | stream as u64);
    rng
}
