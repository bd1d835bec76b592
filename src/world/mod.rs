//! The world (truth): the raster of walls, its ray walker and its physics colliders.

pub mod colliders;
pub mod designs;
pub mod drawing;
pub mod floorplan;
pub mod raster;
pub mod raycast;

pub use raster::World;
pub use raycast::{RayCaster, RayQuery};
