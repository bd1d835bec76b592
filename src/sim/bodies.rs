//! A spatial hash of robot bodies, so that a scan tests only the bodies within its range: with
//! many robots the lidar's body test would otherwise grow with the square of their number.

use super::lidar::Body;

/// Bodies bucketed in square cells at least as large as any query radius.
pub struct BodyIndex {
    cell: f64,
    /// (cell key, body index), sorted.
    entries: Vec<((i64, i64), usize)>,
}

impl BodyIndex {
    /// Buckets `bodies` in cells of `cell` metres (the largest query radius).
    pub fn new(bodies: &[Body], cell: f64) -> Self {
        let cell = cell.max(1e-3);
        let mut entries: Vec<_> = bodies
            .iter()
            .enumerate()
            .map(|(i, b)| (key(b, cell), i))
            .collect();
        entries.sort_unstable();
        Self { cell, entries }
    }

    /// Indices (ascending) of the bodies whose disc comes within `radius` of body `of`'s centre,
    /// `of` itself left out. `radius` must not exceed the cell size.
    pub fn near(&self, bodies: &[Body], of: usize, radius: f64, out: &mut Vec<usize>) {
        out.clear();
        let (kx, ky) = key(&bodies[of], self.cell);
        for dy in -1..=1 {
            for dx in -1..=1 {
                let k = (kx + dx, ky + dy);
                let start = self.entries.partition_point(|e| e.0 < k);
                for &(ek, j) in &self.entries[start..] {
                    if ek != k {
                        break;
                    }
                    let reach = radius + bodies[j].radius;
                    if j != of
                        && (bodies[j].center - bodies[of].center).norm_squared() <= reach * reach
                    {
                        out.push(j);
                    }
                }
            }
        }
        out.sort_unstable();
    }
}

fn key(b: &Body, cell: f64) -> (i64, i64) {
    (
        (b.center.x / cell).floor() as i64,
        (b.center.y / cell).floor() as i64,
    )
}

#[cfg(test)]
mod tests {
    use super::*;
    use nalgebra::Point2;
    use rand::{RngExt, SeedableRng};

    #[test]
    fn finds_exactly_the_bodies_in_reach() {
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(2);
        let bodies: Vec<Body> = (0..300)
            .map(|_| Body {
                center: Point2::new(rng.random_range(-20.0..20.0), rng.random_range(-20.0..20.0)),
                radius: 0.2,
            })
            .collect();
        let index = BodyIndex::new(&bodies, 4.2);
        let mut got = Vec::new();
        for i in 0..bodies.len() {
            index.near(&bodies, i, 4.0, &mut got);
            let expected: Vec<usize> = (0..bodies.len())
                .filter(|&j| j != i && (bodies[j].center - bodies[i].center).norm() <= 4.2)
                .collect();
            assert_eq!(got, expected);
        }
    }
}
