//! What robots send: the partial maps a robot holds — its own and those of teammates it merged,
//! each with its pose in the sender's map frame — each as ROS publishes a map
//! (`nav_msgs/OccupancyGrid`: one signed byte per cell, −1 unknown, 0 free, 100 occupied); the
//! sender's SLAM poses (for rendezvous hints) and its sightings of teammates. Its size on the air
//! is the deflate-compressed encoding.
//!
//! Sending the parts rather than one fused raster keeps every fusion a single resampling of the
//! original maps: a fused map sent on and fused again would widen walls at every hop, and bring
//! the receiver's own older map back to it, offset by the transform's error.

use crate::grid::{CellState, OccupancyGrid};
use crate::pose::{Pose2, xy_theta};
use crate::robot::Sighting;
use crate::slam::TrajectoryPoint;
use flate2::Compression;
use flate2::write::DeflateEncoder;
use std::io::Write;

/// One robot's partial map, as held by a sender.
#[derive(Debug, Clone)]
pub struct Part {
    /// The robot that built it.
    pub owner: usize,
    /// Its owner's scan count when it was built (a higher one is newer).
    pub version: u64,
    /// Pose of its map frame in the sender's map frame.
    pub pose: Pose2,
    /// The map (ternary, as decoded).
    pub map: OccupancyGrid,
}

/// A map in flight or delivered.
#[derive(Debug, Clone)]
pub struct MapMessage {
    /// Sender (robot index).
    pub from: usize,
    /// Receiver (robot index; `None` for the server).
    pub to: Option<usize>,
    /// Sender's running count of messages: a new one replaces the receiver's older copy.
    pub sequence: u64,
    /// Send time (s).
    pub sent_at: f64,
    /// Arrival time (s).
    pub arrives_at: f64,
    /// The partial maps the sender holds, its own first.
    pub parts: Vec<Part>,
    /// The sender's SLAM poses.
    pub trajectory: Vec<TrajectoryPoint>,
    /// The sender's sightings of teammates.
    pub sightings: Vec<Sighting>,
    /// Compressed size (bytes).
    pub bytes: usize,
}

/// The ternary map a receiver decodes from `map`, and the compressed size of its encoding.
pub fn encode(map: &OccupancyGrid) -> (OccupancyGrid, usize) {
    let states = map.states();
    let cells: Vec<u8> = states
        .iter()
        .map(|s| match s {
            CellState::Unknown => 0xff, // −1 as a signed byte
            CellState::Free => 0,
            CellState::Occupied => 100,
        })
        .collect();
    let mut encoder = DeflateEncoder::new(Vec::new(), Compression::fast());
    let compressed = encoder
        .write_all(&map_header(map))
        .and_then(|_| encoder.write_all(&cells))
        .and_then(|_| encoder.finish())
        .map(|v| v.len())
        .unwrap_or(cells.len());
    (
        OccupancyGrid::from_states(*map.geometry(), &states),
        compressed,
    )
}

/// Bytes of a message besides its maps: poses as f32 (time, x, y, θ), sightings as (time, id,
/// relative x, y, θ, own x, y, θ), and each part's owner, version and pose.
pub fn extra_bytes(poses: usize, sightings: usize, parts: usize) -> usize {
    poses * 16 + sightings * 32 + parts * 24
}

/// The `MapMetaData` of the message: resolution, size, origin.
fn map_header(map: &OccupancyGrid) -> Vec<u8> {
    let g = map.geometry();
    let (x, y, t) = xy_theta(g.origin());
    let mut h = Vec::with_capacity(40);
    h.extend_from_slice(&(g.resolution() as f32).to_le_bytes());
    h.extend_from_slice(&(g.width() as u32).to_le_bytes());
    h.extend_from_slice(&(g.height() as u32).to_le_bytes());
    for v in [x, y, t] {
        h.extend_from_slice(&v.to_le_bytes());
    }
    h
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::grid::GridGeometry;
    use crate::pose::Pose2;

    #[test]
    fn a_map_compresses_and_decodes_to_its_ternary_view() {
        let g = GridGeometry::new(0.05, Pose2::identity(), 200, 200).unwrap();
        let mut grid = OccupancyGrid::new(g);
        for c in 20..180 {
            grid.log_odds_mut()[g.index(c, 100)] = 2.0;
            for r in 60..100 {
                grid.log_odds_mut()[g.index(c, r)] = -1.5;
            }
        }
        let (decoded, bytes) = encode(&grid);
        assert_eq!(decoded.states(), grid.states());
        // 40 000 cells of three values in large runs compress a hundredfold at least.
        assert!(bytes > 20 && bytes < 400, "{bytes}");
    }
}
