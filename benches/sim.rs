//! Simulation speed (physics + lidar, no output): the shipped classroom-three scenario, crowds of
//! 100 robots with 360-beam lidars, and how the cost grows from 1 to 1000 robots. Each benchmark
//! simulates one second; real-time factor = 1 s / measured time.

use criterion::{BenchmarkId, Criterion, criterion_group, criterion_main};
use mrmap::pose::pose;
use mrmap::scenario::{LidarSpec, RobotSpec, Scenario, ScriptStep, builtin};
use mrmap::sim::Simulation;
use mrmap::world::{World, drawing::Canvas};
use std::hint::black_box;

/// A 60 × 60 m floor of 6 m rooms joined by 2 m doors.
fn big_floor() -> World {
    let mut c = Canvas::new(60.0, 60.0, 0.05);
    c.border(0.1);
    for k in 1..10 {
        let at = 6.0 * k as f64;
        for j in 0..10 {
            let (lo, hi) = (6.0 * j as f64, 6.0 * (j + 1) as f64);
            c.rect(at - 0.05, lo, at + 0.05, lo + 2.0)
                .rect(at - 0.05, hi - 2.0, at + 0.05, hi);
            c.rect(lo, at - 0.05, lo + 2.0, at + 0.05)
                .rect(hi - 2.0, at - 0.05, hi, at + 0.05);
        }
    }
    c.into_world()
}

/// `n` robots on a lattice over the floor, each driving a slow circle, with 360-beam lidars.
fn crowd(n: usize, floor: &World) -> Scenario {
    let template = builtin::builtin("classroom-three").unwrap().unwrap();
    // The densest lattice whose points clear the walls by a margin still has n points.
    let mut spacing = 58.0 / (n as f64).sqrt();
    let points = loop {
        let side = (58.0 / spacing) as usize + 1;
        let points: Vec<(f64, f64)> = (0..side * side)
            .map(|k| {
                (
                    1.0 + (k % side) as f64 * spacing,
                    1.0 + (k / side) as f64 * spacing,
                )
            })
            .filter(|&(x, y)| {
                x < 59.0 && y < 59.0 && !floor.disc_hits_wall(&nalgebra::Point2::new(x, y), 0.5)
            })
            .collect();
        if points.len() >= n {
            break points;
        }
        spacing *= 0.95;
    };
    let robots = (0..n)
        .map(|i| {
            let (x, y) = points[i];
            RobotSpec {
                name: format!("r{i}"),
                start: pose(x, y, 0.0),
                radius: 0.15,
                lidar: LidarSpec {
                    beams: 360,
                    fov: std::f64::consts::TAU,
                    ..LidarSpec::default()
                },
                script: vec![ScriptStep::Velocity {
                    v: 0.3,
                    w: 0.3,
                    duration: 1e4,
                }],
                ..template.robots[0].clone()
            }
        })
        .collect();
    Scenario {
        robots,
        duration: Some(1e4),
        ..template
    }
}

fn one_second(sim: &mut Simulation) {
    let steps = (1.0 / sim.dt()).round() as usize;
    for _ in 0..steps {
        black_box(sim.step());
    }
}

fn bench_sim(c: &mut Criterion) {
    let scenario = builtin::builtin("classroom-three").unwrap().unwrap();
    let world = builtin::load_world(&scenario).unwrap();
    let mut group = c.benchmark_group("sim_one_second");
    group.bench_function("classroom-three", |b| {
        let mut sim = Simulation::new(&scenario, &world).unwrap();
        b.iter(|| one_second(&mut sim))
    });
    let floor = big_floor();
    for n in [1usize, 10, 100, 300, 1000] {
        let s = crowd(n, &floor);
        let mut sim = match Simulation::new(&s, &floor) {
            Ok(sim) => sim,
            Err(e) => panic!("crowd of {n}: {e}"),
        };
        group.bench_with_input(BenchmarkId::new("crowd_360_beams", n), &n, |b, _| {
            b.iter(|| one_second(&mut sim))
        });
    }
    group.finish();
}

criterion_group! {
    name = benches;
    config = Criterion::default().sample_size(10).measurement_time(std::time::Duration::from_secs(3)).warm_up_time(std::time::Duration::from_millis(500));
    targets = bench_sim
}
criterion_main!(benches);
