//! The simulator beside Stage 4.3 on Stage's own `simple.world` (the cave, 16 × 16 m at
//! `resolution 0.02`; pioneers with a 0–8 m, 180° laser at 10 Hz, wandering), with 1, 3, 10 and
//! 100 robots on the cave and 1000 on the cave stretched to 32 × 32 m; robots on free 0.6 m slots
//! with random headings (seeded), lasers of 180 and of 360 samples. Physics, lasers and the wander
//! controller only, as Stage (no SLAM). Each benchmark simulates one second; the real-time factor
//! is one second over the time measured. Skipped without `../shared/data/stage-worlds`.
//!
//! Stage 4.3 run headless (`stage -g`, one thread) on these worlds gave, for 180 / 360 samples:
//! 1 robot 596× / 427×, 3 robots 309× / 169×, 10 robots 75× / 46×, 100 robots 4.3× / 2.5×,
//! 1000 robots 0.19× / 0.12×. `benches/stage_compare.sh` prints mrmap's factors as ratios to them.

use criterion::{BenchmarkId, Criterion, criterion_group, criterion_main};
use mrmap::pose::pose;
use mrmap::scenario::{Scenario, builtin, stage_world};
use mrmap::sim::Simulation;
use mrmap::world::World;
use rand::{RngExt, SeedableRng};
use rand_chacha::ChaCha8Rng;
use std::hint::black_box;
use std::path::PathBuf;

fn simple_world() -> Option<Scenario> {
    let path =
        PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../shared/data/stage-worlds/simple.world");
    path.exists().then(|| {
        stage_world::load(&path, None)
            .expect("simple.world converts")
            .0
    })
}

/// `n` copies of the world's first robot on free 0.6 m slots, random headings, `samples` beams.
fn crowd(base: &Scenario, world: &World, n: usize, samples: usize) -> Scenario {
    let template = base.robots[0].clone();
    let g = world.geometry();
    let (w, h) = g.extent();
    let o = g.origin().translation.vector;
    let mut slots = Vec::new();
    let mut y = o.y + 0.3;
    while y < o.y + h - 0.3 {
        let mut x = o.x + 0.3;
        while x < o.x + w - 0.3 {
            let p = nalgebra::Point2::new(x, y);
            if world.contains_disc(&p, 0.3) && !world.disc_hits_wall(&p, 0.3) {
                slots.push((x, y));
            }
            x += 0.6;
        }
        y += 0.6;
    }
    assert!(
        slots.len() >= n,
        "{} free slots for {n} robots",
        slots.len()
    );
    let mut rng = ChaCha8Rng::seed_from_u64(n as u64);
    let robots = (0..n)
        .map(|i| {
            let k = rng.random_range(i..slots.len());
            slots.swap(i, k);
            let (x, y) = slots[i];
            let mut r = template.clone();
            r.name = format!("r{i}");
            r.start = pose(
                x,
                y,
                rng.random_range(-std::f64::consts::PI..std::f64::consts::PI),
            );
            r.lidar.beams = samples;
            r
        })
        .collect();
    Scenario {
        robots,
        duration: Some(1e5),
        ..base.clone()
    }
}

fn one_second(sim: &mut Simulation) {
    let steps = (1.0 / sim.dt()).round() as usize;
    for _ in 0..steps {
        black_box(sim.step());
    }
}

fn bench_stage(c: &mut Criterion) {
    let Some(base) = simple_world() else {
        eprintln!("stage_compare: ../shared/data/stage-worlds/simple.world is absent; skipped");
        return;
    };
    let cave = builtin::load_world(&base).unwrap();
    let mut stretched = base.clone();
    if let Some(fp) = &mut stretched.world.stage_floorplan {
        fp.size = [32.0, 32.0];
    }
    let big_cave = builtin::load_world(&stretched).unwrap();
    let mut group = c.benchmark_group("stage_simple_world_one_second");
    for samples in [180usize, 360] {
        for n in [1usize, 3, 10, 100, 1000] {
            let (scenario_base, world) = if n == 1000 {
                (&stretched, &big_cave)
            } else {
                (&base, &cave)
            };
            let scenario = crowd(scenario_base, world, n, samples);
            let mut sim = Simulation::new(&scenario, world).unwrap();
            // Past the first second, where everyone accelerates from rest.
            one_second(&mut sim);
            group.bench_with_input(
                BenchmarkId::new(format!("{samples}_samples"), n),
                &n,
                |b, _| b.iter(|| one_second(&mut sim)),
            );
        }
    }
    group.finish();
}

criterion_group! {
    name = benches;
    config = Criterion::default().sample_size(10).measurement_time(std::time::Duration::from_secs(3)).warm_up_time(std::time::Duration::from_millis(500));
    targets = bench_stage
}
criterion_main!(benches);
