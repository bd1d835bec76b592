//! Wall colliders for the physics engine: the wall cells of the raster covered exactly by few
//! axis-aligned rectangles (runs of wall cells in a row, merged with identical runs in the rows
//! above). Interior cells of thick walls cost nothing extra, and a straight wall is one box.

use super::World;

/// A rectangle of cells: columns `col0..col1`, rows `row0..row1` (half-open).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct CellRect {
    /// First column.
    pub col0: usize,
    /// First row.
    pub row0: usize,
    /// One past the last column.
    pub col1: usize,
    /// One past the last row.
    pub row1: usize,
}

/// Rectangles that together cover exactly the world's wall cells, without overlap.
pub fn wall_rectangles(world: &World) -> Vec<CellRect> {
    let (w, h) = (world.geometry().width(), world.geometry().height());
    let walls = world.walls();
    let mut done = Vec::new();
    // Rectangles still growing upwards, keyed by their column span.
    let mut open: Vec<CellRect> = Vec::new();
    for row in 0..h {
        let mut runs = Vec::new();
        let mut col = 0;
        while col < w {
            if walls[row * w + col] {
                let start = col;
                while col < w && walls[row * w + col] {
                    col += 1;
                }
                runs.push((start, col));
            } else {
                col += 1;
            }
        }
        let mut next_open = Vec::with_capacity(runs.len());
        for (c0, c1) in runs {
            if let Some(pos) = open.iter().position(|r| r.col0 == c0 && r.col1 == c1) {
                let mut r = open.swap_remove(pos);
                r.row1 = row + 1;
                next_open.push(r);
            } else {
                next_open.push(CellRect {
                    col0: c0,
                    row0: row,
                    col1: c1,
                    row1: row + 1,
                });
            }
        }
        done.append(&mut open);
        open = next_open;
    }
    done.append(&mut open);
    done.sort_by_key(|r| (r.row0, r.col0));
    done
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::grid::GridGeometry;
    use crate::pose::pose;
    use rand::{RngExt, SeedableRng};

    #[test]
    fn rectangles_cover_walls_exactly_once() {
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(5);
        for _ in 0..20 {
            let (w, h) = (rng.random_range(1..40), rng.random_range(1..40));
            let walls: Vec<bool> = (0..w * h).map(|_| rng.random::<f64>() < 0.4).collect();
            let world = World::from_walls(
                GridGeometry::new(0.1, pose(0.0, 0.0, 0.0), w, h).unwrap(),
                walls.clone(),
            );
            let mut cover = vec![0u32; w * h];
            for r in wall_rectangles(&world) {
                for row in r.row0..r.row1 {
                    for col in r.col0..r.col1 {
                        cover[row * w + col] += 1;
                    }
                }
            }
            for i in 0..w * h {
                assert_eq!(cover[i], u32::from(walls[i]));
            }
        }
    }

    #[test]
    fn a_thick_straight_wall_is_one_box() {
        let (w, h) = (10, 8);
        let walls = (0..w * h).map(|i| (2..5).contains(&(i % w))).collect();
        let world = World::from_walls(
            GridGeometry::new(0.1, pose(0.0, 0.0, 0.0), w, h).unwrap(),
            walls,
        );
        assert_eq!(
            wall_rectangles(&world),
            vec![CellRect {
                col0: 2,
                row0: 0,
                col1: 5,
                row1: 8
            }]
        );
    }
}
