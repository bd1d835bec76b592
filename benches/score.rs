//! Scoring speed: a global map of the seed's size (3329 × 2177 cells at 0.01 m) against a truth of
//! the same extent at 0.02 m, and, as the baseline of the group, a 544 × 544 robot map.

use criterion::{Criterion, criterion_group, criterion_main};
use mrmap::grid::{CellState, OccupancyGrid};
use mrmap::pose::Pose2;
use mrmap::score::score_map;
use mrmap::world::drawing::Canvas;
use rand::{RngExt, SeedableRng};
use std::hint::black_box;

/// A 33.3 × 21.8 m floor of rooms at `res`.
fn floor(res: f64) -> OccupancyGrid {
    let mut c = Canvas::new(33.29, 21.77, res);
    c.border(0.1);
    for k in 1..6 {
        let x = 5.5 * k as f64;
        c.rect(x, 0.0, x + 0.1, 8.0).rect(x, 10.0, x + 0.1, 21.77);
    }
    c.rect(0.0, 10.5, 33.29, 10.6);
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(1);
    for _ in 0..40 {
        let (x, y) = (rng.random_range(1.0..32.0), rng.random_range(1.0..20.0));
        c.rect(x, y, x + 0.8, y + 0.5);
    }
    c.into_world().to_map().to_occupancy()
}

/// `truth` seen through a map of `res` with unknown patches.
fn noisy_map(truth: &OccupancyGrid, res: f64) -> OccupancyGrid {
    let (w, h) = truth.geometry().extent();
    let g = mrmap::grid::GridGeometry::new(
        res,
        Pose2::identity(),
        (w / res).round() as usize,
        (h / res).round() as usize,
    )
    .unwrap();
    let mut states = mrmap::grid::resample::PlacedGrid::unmoved(truth).states_on(&g);
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(2);
    for s in &mut states {
        if rng.random_bool(0.2) {
            *s = CellState::Unknown;
        }
    }
    OccupancyGrid::from_states(g, &states)
}

fn scoring(c: &mut Criterion) {
    let mut group = c.benchmark_group("score");
    group.sample_size(10);
    let truth = floor(0.02);
    let small_truth = floor(0.04);
    let robot = noisy_map(&small_truth, 0.04);
    let robot = {
        // A 544 × 544 crop, as the seed's classroom maps.
        let g = mrmap::grid::GridGeometry::new(0.04, Pose2::identity(), 544, 544).unwrap();
        let s = mrmap::grid::resample::PlacedGrid::unmoved(&robot).states_on(&g);
        OccupancyGrid::from_states(g, &s)
    };
    group.bench_function("robot_map_544x544_0.04m", |b| {
        b.iter(|| black_box(score_map(&robot, &Pose2::identity(), &small_truth)))
    });
    let global = noisy_map(&truth, 0.01);
    let (gw, gh) = (global.geometry().width(), global.geometry().height());
    assert!(
        gw.abs_diff(3329) <= 1 && gh.abs_diff(2177) <= 1,
        "{gw} x {gh}"
    );
    group.bench_function("global_map_3329x2177_0.01m", |b| {
        b.iter(|| black_box(score_map(&global, &Pose2::identity(), &truth)))
    });
    group.finish();
}

criterion_group!(benches, scoring);
criterion_main!(benches);
