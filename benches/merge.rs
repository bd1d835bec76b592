//! Map alignment speed: two robots' SLAM maps of the shipped scenarios, as `mrmap run` writes
//! them (544 × 544 at 0.04 m from classroom-three, 1248 × 1248 at 0.02 m from arena1-two), aligned
//! from scratch, and the first pair again near its known transform (what the exchange runs for a
//! pair that is valid already). The baseline of the group is the 544-cell pair. The `rounding` group weighs the
//! hot loops' floor and round (`mrmap::numeric`) against the standard library's, its baseline.

use criterion::{Criterion, criterion_group, criterion_main};
use mrmap::grid::OccupancyGrid;
use mrmap::merge::{AlignOptions, align, align::align_near};
use mrmap::numeric::{floor_i32, round_i64};
use mrmap::run::{RunOptions, run};
use mrmap::scenario::builtin;
use std::hint::black_box;

fn robot_maps(
    scenario: &str,
    duration: Option<f64>,
    pair: (usize, usize),
) -> (OccupancyGrid, OccupancyGrid) {
    let dir = tempfile::tempdir().unwrap();
    let opts = RunOptions {
        out: dir.path().join("out"),
        seed: None,
        duration,
        progress: false,
        bag: None,
        ros2: None,
    };
    let s = builtin::builtin(scenario).unwrap().unwrap();
    let report = run(s, &opts).unwrap();
    let load = |i: usize| {
        let name = &report.robots[i].name;
        mrmap::grid::MapServerMap::load(&opts.out.join("robots").join(name).join("map.yaml"))
            .unwrap()
            .to_occupancy()
    };
    (load(pair.0), load(pair.1))
}

fn alignment(c: &mut Criterion) {
    let mut group = c.benchmark_group("align");
    group.sample_size(10);
    let (a, b) = robot_maps("classroom-three", None, (0, 2));
    group.bench_function("classroom_544cells_0.04m", |bench| {
        bench.iter(|| black_box(align(&a, &b, &AlignOptions::default(), None)))
    });
    // What the exchange runs for a pair that is valid already: a search near its transform.
    let known = align(&a, &b, &AlignOptions::default(), None)
        .transform()
        .expect("classroom-three's robots 0 and 2 align");
    group.bench_function("classroom_near_known_transform", |bench| {
        bench.iter(|| black_box(align_near(&a, &b, &AlignOptions::default(), &known)))
    });
    let (a, b) = robot_maps("arena1-two", None, (0, 1));
    group.bench_function("arena1_1248cells_0.02m", |bench| {
        bench.iter(|| black_box(align(&a, &b, &AlignOptions::default(), None)))
    });
    group.finish();
}

fn rounding(c: &mut Criterion) {
    let mut group = c.benchmark_group("rounding");
    // Cell coordinates as the Hough binning and the field interpolation see them.
    let values: Vec<f64> = (0..4096)
        .map(|i| (i as f64 * 0.618_034).fract() * 600.0 - 50.0)
        .collect();
    // Generic, not a function pointer: each variant is inlined into its loop as in the code.
    fn time(
        group: &mut criterion::BenchmarkGroup<'_, criterion::measurement::WallTime>,
        values: &[f64],
        name: &str,
        round: impl Fn(f64) -> i64,
    ) {
        group.bench_function(name, |bench| {
            bench.iter(|| black_box(values).iter().map(|&x| round(x)).sum::<i64>())
        });
    }
    time(&mut group, &values, "std_floor", |x| x.floor() as i64);
    time(&mut group, &values, "floor_i32", |x| {
        i64::from(floor_i32(x))
    });
    time(&mut group, &values, "std_round", |x| x.round() as i64);
    time(&mut group, &values, "round_i64", round_i64);
    group.finish();
}

criterion_group!(benches, alignment, rounding);
criterion_main!(benches);
