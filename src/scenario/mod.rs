//! Scenarios: a TOML file naming the world, the time step, the seed and the robots with their
//! sensors and teleop scripts. Parsing rejects unknown keys; validation rejects every value that
//! makes no sense (NaN, infinity, non-positive rates, robots inside walls) with the field's name.

pub mod builtin;
mod checker;
mod config;
mod exchange;
pub mod stage_world;
pub mod worldfile;

pub use config::{
    BoxSpec, DriveLimits, LidarSpec, OdometryNoise, RobotSpec, Scenario, ScriptStep, SlamSpec,
    StageFloorplanSpec, WorldSpec,
};
pub use exchange::{ExchangePolicy, ExchangeSpec, FiducialSpec, LinkSpec, ValidationSpec};
