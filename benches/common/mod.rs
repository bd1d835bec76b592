//! Shared fixtures of the benchmarks.
#![allow(dead_code)]

use mrmap::world::{World, drawing::Canvas};
use rand::{RngExt, SeedableRng};
use std::path::Path;

/// Stage's `cave.png` (500 × 500, 16 m) from the shared data when it is there, else a synthetic
/// 500 × 500 world of random boxes and discs.
pub fn world_500() -> (String, World) {
    let cave = Path::new(env!("CARGO_MANIFEST_DIR")).join("../shared/data/maps/cave.png");
    if let Ok(w) = World::load(&cave, 16.0 / 500.0, [0.0, 0.0]) {
        return ("cave.png".into(), w);
    }
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(1);
    let mut c = Canvas::new(16.0, 16.0, 16.0 / 500.0);
    c.border(0.1);
    for _ in 0..60 {
        let (x, y) = (rng.random_range(0.5..15.0), rng.random_range(0.5..15.0));
        if rng.random::<bool>() {
            c.rect(
                x,
                y,
                x + rng.random_range(0.1..1.5),
                y + rng.random_range(0.1..1.5),
            );
        } else {
            c.disc(x, y, rng.random_range(0.1..0.6));
        }
    }
    ("synthetic".into(), c.into_world())
}

/// `n` rays (x, y, dx, dy) from random free cells in random directions.
pub fn random_rays(world: &World, n: usize, seed: u64) -> Vec<(f64, f64, f64, f64)> {
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(seed);
    let g = world.geometry();
    let mut rays = Vec::with_capacity(n);
    while rays.len() < n {
        let (c, r) = (
            rng.random_range(0..g.width()),
            rng.random_range(0..g.height()),
        );
        if world.is_wall(c, r) {
            continue;
        }
        let p = g.cell_center(c, r);
        let a: f64 = rng.random_range(-std::f64::consts::PI..std::f64::consts::PI);
        rays.push((p.x, p.y, a.cos(), a.sin()));
    }
    rays
}
