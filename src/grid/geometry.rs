//! Grid geometry: resolution, origin pose and size. This type is the only place in mrmap that
//! converts between world (frame) coordinates and cell coordinates; everything else asks it.
//!
//! Conventions (as ROS map_server): the origin is the pose of the outer corner of cell (0, 0);
//! column index grows along the origin's x axis, row index along its y axis. Row 0 is therefore
//! the *bottom* row of a map_server image (images are stored top row first; I/O flips).

use crate::pose::Pose2;
use nalgebra::Point2;

/// The geometry of a regular grid.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct GridGeometry {
    resolution: f64,
    origin: Pose2,
    /// The origin's yaw exactly as given, so that files round-trip to the last digit.
    origin_yaw: f64,
    width: usize,
    height: usize,
}

impl GridGeometry {
    /// A grid of `width × height` cells of `resolution` metres, whose cell (0, 0) has its outer
    /// corner at `origin`. Returns `None` when the resolution is not a positive finite number or the
    /// origin is not finite.
    pub fn new(resolution: f64, origin: Pose2, width: usize, height: usize) -> Option<Self> {
        let finite_origin = origin.translation.x.is_finite()
            && origin.translation.y.is_finite()
            && origin.rotation.angle().is_finite();
        (resolution.is_finite() && resolution > 0.0 && finite_origin).then_some(Self {
            resolution,
            origin_yaw: origin.rotation.angle(),
            origin,
            width,
            height,
        })
    }

    /// As [`GridGeometry::new`], with the origin given as (x, y, yaw); `origin_yaw` returns `yaw`
    /// unchanged.
    pub fn from_origin_xy_yaw(
        resolution: f64,
        origin: [f64; 3],
        width: usize,
        height: usize,
    ) -> Option<Self> {
        let mut g = Self::new(
            resolution,
            crate::pose::pose(origin[0], origin[1], origin[2]),
            width,
            height,
        )?;
        g.origin_yaw = origin[2];
        Some(g)
    }

    /// The origin's yaw (rad), as given.
    pub fn origin_yaw(&self) -> f64 {
        self.origin_yaw
    }

    /// Cell size in metres.
    pub fn resolution(&self) -> f64 {
        self.resolution
    }
    /// Pose of the outer corner of cell (0, 0) in the grid's frame.
    pub fn origin(&self) -> &Pose2 {
        &self.origin
    }
    /// Number of columns.
    pub fn width(&self) -> usize {
        self.width
    }
    /// Number of rows.
    pub fn height(&self) -> usize {
        self.height
    }
    /// Number of cells.
    pub fn len(&self) -> usize {
        self.width * self.height
    }
    /// True for a grid with no cell.
    pub fn is_empty(&self) -> bool {
        self.len() == 0
    }
    /// Width and height in metres.
    pub fn extent(&self) -> (f64, f64) {
        (
            self.width as f64 * self.resolution,
            self.height as f64 * self.resolution,
        )
    }

    /// The grid's four corners in its frame (origin applied): min corner, then along x, along y,
    /// and the far corner.
    pub fn corners(&self) -> [Point2<f64>; 4] {
        let (w, h) = (self.width as f64, self.height as f64);
        [(0.0, 0.0), (w, 0.0), (0.0, h), (w, h)].map(|(c, r)| self.from_cell_coords(c, r))
    }

    /// The axis-aligned box (min, max) of the grid's corners in its frame.
    pub fn bounds(&self) -> (Point2<f64>, Point2<f64>) {
        let mut lo = Point2::new(f64::INFINITY, f64::INFINITY);
        let mut hi = Point2::new(f64::NEG_INFINITY, f64::NEG_INFINITY);
        for c in self.corners() {
            lo = Point2::new(lo.x.min(c.x), lo.y.min(c.y));
            hi = Point2::new(hi.x.max(c.x), hi.y.max(c.y));
        }
        (lo, hi)
    }

    /// Continuous cell coordinates (column, row) of a frame point: cell (c, r) spans [c, c+1) × [r, r+1).
    pub fn to_cell_coords(&self, p: &Point2<f64>) -> (f64, f64) {
        let local = self.origin.inverse_transform_point(p);
        (local.x / self.resolution, local.y / self.resolution)
    }

    /// The frame point at continuous cell coordinates (column, row).
    pub fn from_cell_coords(&self, col: f64, row: f64) -> Point2<f64> {
        self.origin
            .transform_point(&Point2::new(col * self.resolution, row * self.resolution))
    }

    /// The cell containing a frame point, if inside the grid.
    pub fn cell_of(&self, p: &Point2<f64>) -> Option<(usize, usize)> {
        let (c, r) = self.to_cell_coords(p);
        self.cell_at(c.floor(), r.floor())
    }

    /// The cell with integer-valued coordinates (column, row), if inside the grid.
    pub fn cell_at(&self, col: f64, row: f64) -> Option<(usize, usize)> {
        let inside =
            col >= 0.0 && row >= 0.0 && col < self.width as f64 && row < self.height as f64;
        inside.then_some((col as usize, row as usize))
    }

    /// Centre of cell (column, row) in the grid's frame.
    pub fn cell_center(&self, col: usize, row: usize) -> Point2<f64> {
        self.from_cell_coords(col as f64 + 0.5, row as f64 + 0.5)
    }

    /// Flat index of cell (column, row).
    pub fn index(&self, col: usize, row: usize) -> usize {
        debug_assert!(col < self.width && row < self.height);
        row * self.width + col
    }

    /// (column, row) of a flat index.
    pub fn col_row(&self, index: usize) -> (usize, usize) {
        (index % self.width, index / self.width)
    }

    /// True when the origin has no rotation (the common case, which allows fast paths).
    pub fn is_axis_aligned(&self) -> bool {
        self.origin.rotation.angle() == 0.0
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::pose::pose;

    #[test]
    fn world_to_cell_and_back_with_rotated_origin() {
        let g = GridGeometry::new(0.05, pose(-10.0, -10.0, 0.3), 384, 384).unwrap();
        for &(c, r) in &[(0usize, 0usize), (10, 20), (383, 383), (100, 7)] {
            let p = g.cell_center(c, r);
            assert_eq!(g.cell_of(&p), Some((c, r)));
            let (fc, fr) = g.to_cell_coords(&p);
            assert!((fc - (c as f64 + 0.5)).abs() < 1e-9 && (fr - (r as f64 + 0.5)).abs() < 1e-9);
        }
        assert_eq!(
            g.cell_of(&pose(-10.0, -10.0, 0.3).transform_point(&Point2::new(-0.01, 0.0))),
            None
        );
    }

    #[test]
    fn origin_is_outer_corner_of_first_cell() {
        let g = GridGeometry::new(0.5, pose(1.0, 2.0, 0.0), 4, 3).unwrap();
        let c = g.cell_center(0, 0);
        assert!((c.x - 1.25).abs() < 1e-12 && (c.y - 2.25).abs() < 1e-12);
        assert_eq!(g.cell_of(&Point2::new(2.99, 3.49)), Some((3, 2)));
        assert_eq!(g.cell_of(&Point2::new(3.0, 2.1)), None);
    }

    #[test]
    fn rejects_bad_resolution_and_nan_origin() {
        assert!(GridGeometry::new(0.0, pose(0.0, 0.0, 0.0), 1, 1).is_none());
        assert!(GridGeometry::new(-1.0, pose(0.0, 0.0, 0.0), 1, 1).is_none());
        assert!(GridGeometry::new(f64::NAN, pose(0.0, 0.0, 0.0), 1, 1).is_none());
        assert!(GridGeometry::new(0.1, pose(f64::NAN, 0.0, 0.0), 1, 1).is_none());
    }
}
