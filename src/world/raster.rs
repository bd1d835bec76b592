//! The world: a raster of walls in the world frame (dark pixels are walls), as Stage's floorplan.

use crate::error::{Error, Result};
use crate::grid::map_server::{GrayImage, decode_gray_image, read_gray_image};
use crate::grid::{GridGeometry, MapServerMap, map_server};
use crate::pose::pose;
use crate::world::raycast::side_past_the_limit;
use nalgebra::Point2;
use std::path::Path;

/// Pixels darker than this (channel average) are walls.
pub const WALL_LEVEL: u8 = 128;

/// A raster world: which cells are walls. Row 0 is the bottom row; the origin is the world-frame
/// position of the bottom-left corner, with no rotation.
#[derive(Debug, Clone)]
pub struct World {
    geometry: GridGeometry,
    walls: Vec<bool>,
}

impl World {
    /// A world from a wall mask (row-major, row 0 at the bottom).
    pub fn from_walls(geometry: GridGeometry, walls: Vec<bool>) -> Self {
        assert_eq!(walls.len(), geometry.len(), "one flag per cell");
        assert!(geometry.is_axis_aligned(), "worlds are axis-aligned");
        Self { geometry, walls }
    }

    /// Loads a PNG/PGM image with `resolution` metres per pixel and bottom-left corner at `origin`.
    pub fn load(image: &Path, resolution: f64, origin: [f64; 2]) -> Result<Self> {
        Self::from_image(image, read_gray_image(image)?, resolution, origin)
    }

    /// A world from image bytes; `image` names them in errors.
    pub fn decode(image: &Path, bytes: &[u8], resolution: f64, origin: [f64; 2]) -> Result<Self> {
        Self::from_image(image, decode_gray_image(image, bytes)?, resolution, origin)
    }

    fn from_image(image: &Path, img: GrayImage, resolution: f64, origin: [f64; 2]) -> Result<Self> {
        if let Some(why) = side_past_the_limit(img.width, img.height) {
            return Err(Error::bad_input(image, why));
        }
        let geometry = GridGeometry::new(
            resolution,
            pose(origin[0], origin[1], 0.0),
            img.width,
            img.height,
        )
        .ok_or_else(|| {
            Error::bad_input(
                image,
                format!("invalid resolution {resolution} or origin {origin:?}"),
            )
        })?;
        let mut walls = vec![false; geometry.len()];
        for row in 0..img.height {
            let image_row = img.height - 1 - row;
            for col in 0..img.width {
                walls[row * img.width + col] = img.value[image_row * img.width + col] < WALL_LEVEL;
            }
        }
        if !walls.iter().any(|&w| w) {
            return Err(Error::bad_input(
                image,
                "the world image has no wall (no dark pixel)",
            ));
        }
        Ok(Self { geometry, walls })
    }

    /// The raster's geometry.
    pub fn geometry(&self) -> &GridGeometry {
        &self.geometry
    }

    /// Wall flag per cell (row 0 at the bottom).
    pub fn walls(&self) -> &[bool] {
        &self.walls
    }

    /// True when cell (column, row) is a wall.
    pub fn is_wall(&self, col: usize, row: usize) -> bool {
        self.walls[self.geometry.index(col, row)]
    }

    /// True when the disc of `radius` around `center` lies entirely inside the raster.
    pub fn contains_disc(&self, center: &Point2<f64>, radius: f64) -> bool {
        let (w, h) = self.geometry.extent();
        let o = self.geometry.origin().translation;
        center.x - radius >= o.x
            && center.y - radius >= o.y
            && center.x + radius <= o.x + w
            && center.y + radius <= o.y + h
    }

    /// The world with its outermost ring of cells made walls, as Stage's `boundary 1` bounds a
    /// floorplan (many floorplans draw no outer wall: their edge is the image's).
    pub fn with_boundary(mut self) -> Self {
        let (w, h) = (self.geometry.width(), self.geometry.height());
        for (i, wall) in self.walls.iter_mut().enumerate() {
            let (col, row) = (i % w, i / w);
            *wall |= col == 0 || row == 0 || col + 1 == w || row + 1 == h;
        }
        self
    }

    /// True when the disc of `radius` around `center` overlaps a wall cell.
    pub fn disc_hits_wall(&self, center: &Point2<f64>, radius: f64) -> bool {
        let res = self.geometry.resolution();
        let (cx, cy) = self.geometry.to_cell_coords(center);
        let r = radius / res;
        let (w, h) = (self.geometry.width() as i64, self.geometry.height() as i64);
        let c0 = ((cx - r).floor() as i64).max(0);
        let c1 = ((cx + r).floor() as i64).min(w - 1);
        let r0 = ((cy - r).floor() as i64).max(0);
        let r1 = ((cy + r).floor() as i64).min(h - 1);
        for row in r0..=r1 {
            for col in c0..=c1 {
                if !self.walls[(row * w + col) as usize] {
                    continue;
                }
                // Distance from the disc centre to the cell's square.
                let dx = (col as f64 - cx).max(0.0).max(cx - (col + 1) as f64);
                let dy = (row as f64 - cy).max(0.0).max(cy - (row + 1) as f64);
                if dx * dx + dy * dy < r * r {
                    return true;
                }
            }
        }
        false
    }

    /// The world as a trinary map_server map in the world frame: walls occupied, the rest free.
    pub fn to_map(&self) -> MapServerMap {
        let cells = self
            .walls
            .iter()
            .map(|&w| {
                if w {
                    map_server::OCCUPIED
                } else {
                    map_server::FREE
                }
            })
            .collect();
        MapServerMap::trinary(self.geometry, cells)
    }
}

#[cfg(test)]
impl World {
    /// For tests: an `n` × `n` square of cells of `resolution` (m), origin at (0, 0), walled by
    /// its border cells.
    pub(crate) fn walled_square(n: usize, resolution: f64) -> World {
        let g = GridGeometry::new(resolution, pose(0.0, 0.0, 0.0), n, n).unwrap();
        let walls = (0..n * n)
            .map(|i| i % n == 0 || i / n == 0 || i % n == n - 1 || i / n == n - 1)
            .collect();
        World::from_walls(g, walls)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::world::raycast::MAX_WORLD_SIDE;

    fn boxed(n: usize) -> World {
        World::walled_square(n, 0.1)
    }

    #[test]
    fn disc_overlap_is_exact_at_the_wall_face() {
        let w = boxed(20);
        // The left wall occupies x ∈ [0, 0.1).
        assert!(!w.disc_hits_wall(&Point2::new(0.31, 1.0), 0.2));
        assert!(w.disc_hits_wall(&Point2::new(0.29, 1.0), 0.2));
        assert!(w.contains_disc(&Point2::new(1.0, 1.0), 0.5));
        assert!(!w.contains_disc(&Point2::new(1.9, 1.0), 0.2));
    }

    #[test]
    fn a_boundary_walls_the_edge_of_an_open_floorplan() {
        let g = GridGeometry::new(0.1, pose(0.0, 0.0, 0.0), 6, 4).unwrap();
        let mut walls = vec![false; 24];
        walls[g.index(3, 2)] = true;
        let bounded = World::from_walls(g, walls).with_boundary();
        assert_eq!(bounded.walls().iter().filter(|&&w| w).count(), 16 + 1);
        assert!(bounded.is_wall(0, 3) && bounded.is_wall(5, 0) && bounded.is_wall(3, 2));
        assert!(!bounded.is_wall(1, 1) && !bounded.is_wall(4, 2));
    }

    #[test]
    fn truth_map_marks_walls_occupied() {
        let w = boxed(5);
        let m = w.to_map();
        assert_eq!(
            m.cells
                .iter()
                .filter(|&&v| v == map_server::OCCUPIED)
                .count(),
            16
        );
        assert_eq!(
            m.cells.iter().filter(|&&v| v == map_server::FREE).count(),
            9
        );
    }

    #[test]
    fn a_world_longer_than_single_precision_walks_allow_is_refused() {
        let side = MAX_WORLD_SIDE + 1;
        let mut pgm = format!("P5\n{side} 2\n255\n").into_bytes();
        pgm.extend(std::iter::repeat_n(0u8, 2 * side));
        let err = World::decode(Path::new("strip.pgm"), &pgm, 0.05, [0.0, 0.0])
            .unwrap_err()
            .to_string();
        assert!(
            err.contains("strip.pgm") && err.contains(&format!("may not pass {MAX_WORLD_SIDE}")),
            "{err}"
        );
        let mut at_the_limit = format!("P5\n{MAX_WORLD_SIDE} 2\n255\n").into_bytes();
        at_the_limit.extend(std::iter::repeat_n(0u8, 2 * MAX_WORLD_SIDE));
        assert!(World::decode(Path::new("strip.pgm"), &at_the_limit, 0.05, [0.0, 0.0]).is_ok());
    }
}
