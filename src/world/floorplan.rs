//! A world laid out as Stage lays out a worldfile's floorplan: a bitmap's dark pixels scaled to
//! the model's `size` and placed at its `pose`, boxes for the other static models, all rasterised
//! at the world's `resolution`.
//!
//! Stage (`rotrects_from_image_file`, `BlockGroup::CalcSize`) makes a block of every pixel whose
//! value is at most 127, takes the bounding box of those blocks, and scales that box, not the
//! image, to `size` on each axis (so cells need not be square), centred on the model's pose and
//! turned by its heading. `boundary 1` adds a thin wall along that box.

use super::World;
use super::raycast::side_past_the_limit;
use crate::error::{Error, Result};
use crate::grid::GridGeometry;
use crate::grid::map_server::read_gray_image_within;
use crate::pose::{Pose2, pose};
use nalgebra::Point2;
use std::path::Path;

/// Pixels of this value and below are walls (Stage's threshold of 127, inclusive).
const STAGE_WALL_MAX: u8 = 127;

/// Where a floorplan bitmap goes in the world.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct BitmapPlacement {
    /// The size (m) its dark pixels' bounding box is scaled to.
    pub size: [f64; 2],
    /// The pose of that box's centre in the world (heading in radians).
    pub pose: Pose2,
    /// Whether a wall runs along the box's edge.
    pub boundary: bool,
}

/// A static box (a Stage model that is not a robot): an obstacle of `size` centred at `pose`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct BoxObstacle {
    /// Its sides (m).
    pub size: [f64; 2],
    /// Its centre and heading in the world.
    pub pose: Pose2,
}

/// The bitmap's dark pixels and the map from the floorplan box's frame to them.
struct PlacedBitmap {
    width: usize,
    height: usize,
    wall: Vec<bool>,
    center: [f64; 2],
    scale: [f64; 2],
}

impl PlacedBitmap {
    fn new(bitmap: &Path, placement: &BitmapPlacement, max_cells: usize) -> Result<Self> {
        let image = read_gray_image_within(bitmap, max_cells)?;
        let wall: Vec<bool> = image.value.iter().map(|&v| v <= STAGE_WALL_MAX).collect();
        let (w, h) = (image.width, image.height);
        let (mut c0, mut c1, mut r0, mut r1) = (usize::MAX, 0, usize::MAX, 0);
        for (i, _) in wall.iter().enumerate().filter(|(_, w)| **w) {
            let (col, row) = (i % w, i / w);
            c0 = c0.min(col);
            c1 = c1.max(col);
            r0 = r0.min(row);
            r1 = r1.max(row);
        }
        if c0 == usize::MAX {
            return Err(Error::bad_input(
                bitmap,
                "the floorplan bitmap has no dark pixel (value 127 or below), so nothing to place",
            ));
        }
        // Block coordinates: x to the right, y up, pixel (col, row) spanning
        // [col, col + 1] × [h - 1 - row, h - row].
        let (bw, bh) = ((c1 - c0 + 1) as f64, (r1 - r0 + 1) as f64);
        let center = [
            (c0 + c1 + 1) as f64 / 2.0,
            ((h - 1 - r1) + (h - r0)) as f64 / 2.0,
        ];
        Ok(Self {
            width: w,
            height: h,
            wall,
            center,
            scale: [placement.size[0] / bw, placement.size[1] / bh],
        })
    }

    /// True when a point of the box's frame (centred on the floorplan's pose) falls on a dark
    /// pixel.
    fn is_wall(&self, local: &Point2<f64>) -> bool {
        let x = local.x / self.scale[0] + self.center[0];
        let y = local.y / self.scale[1] + self.center[1];
        if x < 0.0 || y < 0.0 {
            return false;
        }
        let (col, up) = (x.floor() as usize, y.floor() as usize);
        if col >= self.width || up >= self.height {
            return false;
        }
        self.wall[(self.height - 1 - up) * self.width + col]
    }
}

impl World {
    /// The world of a Stage floorplan: `bitmap` placed by `placement`, the `boxes` added, cut into
    /// square cells of `cell` metres over the floorplan's extent. Refuses more than `max_cells`
    /// pixels or cells.
    pub fn from_stage_floorplan(
        bitmap: &Path,
        cell: f64,
        placement: &BitmapPlacement,
        boxes: &[BoxObstacle],
        max_cells: usize,
    ) -> Result<Self> {
        let bad = |m: String| Error::bad_input(bitmap, m);
        if !(cell.is_finite() && cell > 0.0) {
            return Err(bad(format!(
                "the world's cell size {cell} must be positive"
            )));
        }
        let [sx, sy] = placement.size;
        if !(sx.is_finite() && sy.is_finite() && sx > 0.0 && sy > 0.0) {
            return Err(bad(format!(
                "the floorplan's size [{sx} {sy}] must be positive"
            )));
        }
        let placed = PlacedBitmap::new(bitmap, placement, max_cells)?;
        let corners = [(-1.0, -1.0), (1.0, -1.0), (1.0, 1.0), (-1.0, 1.0)]
            .map(|(a, b)| placement.pose * Point2::new(a * sx / 2.0, b * sy / 2.0));
        let (mut lo, mut hi) = (corners[0], corners[0]);
        for c in &corners {
            lo = lo.inf(c);
            hi = hi.sup(c);
        }
        // A hair's slack keeps an exact fit (16 m at 0.02 m) from gaining a sliver column.
        let cols = (((hi.x - lo.x) / cell) - 1e-9).ceil().max(1.0);
        let rows = (((hi.y - lo.y) / cell) - 1e-9).ceil().max(1.0);
        if cols * rows > max_cells as f64 {
            return Err(bad(format!(
                "{cols} × {rows} cells of {cell} m is over the limit of {max_cells} cells"
            )));
        }
        if let Some(why) = side_past_the_limit(cols as usize, rows as usize) {
            return Err(bad(format!("{why} (cells of {cell} m)")));
        }
        let geometry = GridGeometry::new(cell, pose(lo.x, lo.y, 0.0), cols as usize, rows as usize)
            .ok_or_else(|| bad("the floorplan's placement gives no valid raster".into()))?;
        let to_box = placement.pose.inverse();
        let (half_x, half_y) = (sx / 2.0, sy / 2.0);
        let mut walls = vec![false; geometry.len()];
        for row in 0..geometry.height() {
            for col in 0..geometry.width() {
                let local = to_box * geometry.cell_center(col, row);
                let mut wall = placed.is_wall(&local);
                if placement.boundary && !wall {
                    let (dx, dy) = (half_x - local.x.abs(), half_y - local.y.abs());
                    wall = dx >= -cell / 2.0 && dy >= -cell / 2.0 && (dx < cell || dy < cell);
                }
                walls[geometry.index(col, row)] = wall;
            }
        }
        for b in boxes {
            draw_box(&geometry, &mut walls, b);
        }
        Ok(World::from_walls(geometry, walls))
    }
}

impl World {
    /// The world with `boxes` drawn in as walls.
    pub fn with_boxes(self, boxes: &[BoxObstacle]) -> Self {
        if boxes.is_empty() {
            return self;
        }
        let geometry = *self.geometry();
        let mut walls = self.walls().to_vec();
        for b in boxes {
            draw_box(&geometry, &mut walls, b);
        }
        World::from_walls(geometry, walls)
    }
}

/// Marks the cells whose centres lie in the box, and the cell of its centre (a box smaller than
/// a cell still blocks one).
fn draw_box(geometry: &GridGeometry, walls: &mut [bool], b: &BoxObstacle) {
    let (hx, hy) = (b.size[0] / 2.0, b.size[1] / 2.0);
    let reach = hx.hypot(hy);
    let c = b.pose.translation.vector;
    let to_box = b.pose.inverse();
    let (x0, y0) = geometry.to_cell_coords(&Point2::new(c.x - reach, c.y - reach));
    let (x1, y1) = geometry.to_cell_coords(&Point2::new(c.x + reach, c.y + reach));
    let (w, h) = (geometry.width() as f64, geometry.height() as f64);
    let cols = x0.floor().clamp(0.0, w) as usize..x1.ceil().clamp(0.0, w) as usize;
    let rows = y0.floor().clamp(0.0, h) as usize..y1.ceil().clamp(0.0, h) as usize;
    for row in rows {
        for col in cols.clone() {
            let local = to_box * geometry.cell_center(col, row);
            if local.x.abs() <= hx && local.y.abs() <= hy {
                walls[geometry.index(col, row)] = true;
            }
        }
    }
    if let Some((col, row)) = geometry.cell_of(&Point2::new(c.x, c.y)) {
        walls[geometry.index(col, row)] = true;
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::f64::consts::FRAC_PI_2;

    /// A 12 × 8 bitmap whose dark pixels span columns 1..=10 and rows 1..=6 (a frame), with one
    /// dark pixel inside at column 6, row 3 (counted from the top).
    fn bitmap(dir: &Path) -> std::path::PathBuf {
        let mut img = image::GrayImage::from_pixel(12, 8, image::Luma([255]));
        for col in 1..=10 {
            img.put_pixel(col, 1, image::Luma([0]));
            img.put_pixel(col, 6, image::Luma([0]));
        }
        for row in 1..=6 {
            img.put_pixel(1, row, image::Luma([0]));
            img.put_pixel(10, row, image::Luma([100]));
        }
        img.put_pixel(6, 3, image::Luma([127]));
        img.put_pixel(3, 4, image::Luma([128]));
        let path = dir.join("b.png");
        img.save(&path).unwrap();
        path
    }

    /// Where Stage puts the centre of pixel (col, row): its block's centre, relative to the dark
    /// pixels' bounding box centre, scaled by size / box and moved by the pose.
    fn stage_pixel_center(col: f64, row: f64, size: [f64; 2], at: &Pose2) -> Point2<f64> {
        let (box_w, box_h) = (10.0, 6.0);
        let (box_cx, box_cy) = (1.0 + box_w / 2.0, 1.0 + box_h / 2.0);
        let lx = (col + 0.5 - box_cx) * size[0] / box_w;
        // Rows count down from the top of the image; y counts up.
        let ly = (box_cy - (row + 0.5)) * size[1] / box_h;
        at * Point2::new(lx, ly)
    }

    #[test]
    fn a_pixel_lands_where_stage_puts_it() {
        let dir = tempfile::tempdir().unwrap();
        let path = bitmap(dir.path());
        for (size, heading, x, y) in [
            ([10.0, 6.0], 0.0, 0.0, 0.0),
            ([16.0, 6.0], FRAC_PI_2, -3.0, 2.5),
            ([5.0, 5.0], 0.7, 1.0, -1.0),
        ] {
            let at = pose(x, y, heading);
            let placement = BitmapPlacement {
                size,
                pose: at,
                boundary: false,
            };
            let world = World::from_stage_floorplan(&path, 0.02, &placement, &[], 1 << 24).unwrap();
            let g = world.geometry();
            let wall_at = |p: Point2<f64>| {
                let (c, r) = g.cell_of(&p).expect("inside the raster");
                world.is_wall(c, r)
            };
            let lone = stage_pixel_center(6.0, 3.0, size, &at);
            assert!(wall_at(lone), "{size:?} {heading}: pixel (6, 3) at {lone}");
            for (dc, dr) in [(-1.0, 0.0), (1.0, 0.0), (0.0, -1.0), (0.0, 1.0)] {
                let beside = stage_pixel_center(6.0 + dc, 3.0 + dr, size, &at);
                assert!(
                    !wall_at(beside),
                    "{size:?} {heading}: beside the pixel at {beside}"
                );
            }
            // 128 is free for Stage; 100 is a wall.
            assert!(!wall_at(stage_pixel_center(3.0, 4.0, size, &at)));
            assert!(wall_at(stage_pixel_center(10.0, 3.0, size, &at)));
        }
    }

    #[test]
    fn the_boundary_and_boxes_are_walls() {
        let dir = tempfile::tempdir().unwrap();
        let mut img = image::GrayImage::from_pixel(20, 20, image::Luma([255]));
        img.put_pixel(0, 0, image::Luma([0]));
        img.put_pixel(19, 19, image::Luma([0]));
        let path = dir.path().join("open.png");
        img.save(&path).unwrap();
        let placement = BitmapPlacement {
            size: [4.0, 4.0],
            pose: pose(0.0, 0.0, 0.0),
            boundary: true,
        };
        let boxes = [BoxObstacle {
            size: [0.5, 0.3],
            pose: pose(1.0, 0.5, 0.0),
        }];
        let world = World::from_stage_floorplan(&path, 0.1, &placement, &boxes, 1 << 20).unwrap();
        assert_eq!(
            (world.geometry().width(), world.geometry().height()),
            (40, 40)
        );
        let wall = |x: f64, y: f64| {
            let (c, r) = world.geometry().cell_of(&Point2::new(x, y)).unwrap();
            world.is_wall(c, r)
        };
        assert!(wall(-1.98, 0.3) && wall(1.98, -1.0) && wall(0.0, 1.97) && wall(0.5, -1.99));
        assert!(!wall(-1.85, 0.3) && !wall(0.0, 0.0));
        assert!(wall(1.0, 0.5) && wall(1.15, 0.55) && !wall(1.35, 0.5) && !wall(1.0, 0.75));
    }

    #[test]
    fn a_blank_bitmap_or_too_many_cells_is_refused() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("blank.png");
        image::GrayImage::from_pixel(5, 5, image::Luma([200]))
            .save(&path)
            .unwrap();
        let placement = BitmapPlacement {
            size: [4.0, 4.0],
            pose: pose(0.0, 0.0, 0.0),
            boundary: true,
        };
        let err = World::from_stage_floorplan(&path, 0.1, &placement, &[], 1000)
            .unwrap_err()
            .to_string();
        assert!(
            err.contains("blank.png") && err.contains("no dark pixel"),
            "{err}"
        );
        let framed = bitmap(dir.path());
        let err = World::from_stage_floorplan(&framed, 0.001, &placement, &[], 1000)
            .unwrap_err()
            .to_string();
        assert!(err.contains("over the limit"), "{err}");
        // A strip within the cell budget but longer than the walks allow.
        let strip = BitmapPlacement {
            size: [1400.0, 0.02],
            ..placement
        };
        let err = World::from_stage_floorplan(&framed, 0.02, &strip, &[], 1 << 20)
            .unwrap_err()
            .to_string();
        assert!(
            err.contains("b.png")
                && err.contains("70000 × 1 cells")
                && err.contains("may not pass"),
            "{err}"
        );
    }
}
