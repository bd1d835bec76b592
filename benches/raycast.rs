//! Ray casting on a 500 × 500 world: the skipping walker against the plain cell-by-cell walk
//! (Amanatides–Woo) and parry2d's shape tree over the same wall boxes, in one run; and scans as
//! the lidar casts them, by the SIMD walker and the portable one.

mod common;

use criterion::{Criterion, Throughput, criterion_group, criterion_main};
use mrmap::world::{RayCaster, RayQuery, colliders::wall_rectangles};
use parry2d::math::{Pose, Vector};
use parry2d::query::{Ray, RayCast};
use parry2d::shape::{Compound, Cuboid, SharedShape};
use std::hint::black_box;

fn bench_raycast(c: &mut Criterion) {
    let (name, world) = common::world_500();
    let caster = RayCaster::new(&world);
    let rays = common::random_rays(&world, 20_000, 7);
    let g = world.geometry();
    let shapes: Vec<(Pose, SharedShape)> = wall_rectangles(&world)
        .into_iter()
        .map(|r| {
            let lo = g.from_cell_coords(r.col0 as f64, r.row0 as f64);
            let hi = g.from_cell_coords(r.col1 as f64, r.row1 as f64);
            let half = (hi - lo) / 2.0;
            let center = lo + half;
            (
                Pose::from_translation(Vector::new(center.x as f32, center.y as f32)),
                SharedShape::new(Cuboid::new(Vector::new(half.x as f32, half.y as f32))),
            )
        })
        .collect();
    let compound = Compound::new(shapes);
    for max_range in [8.0, 30.0] {
        let mut group = c.benchmark_group(format!("raycast_{name}_range_{max_range}m"));
        group.throughput(Throughput::Elements(rays.len() as u64));
        group.bench_function("skipping_walker", |b| {
            b.iter(|| {
                let mut sum = 0.0;
                for &(x, y, dx, dy) in &rays {
                    sum += caster.cast(x, y, dx, dy, max_range).unwrap_or(max_range);
                }
                black_box(sum)
            })
        });
        let queries: Vec<RayQuery> = rays
            .iter()
            .map(|&(x, y, dx, dy)| RayQuery {
                x,
                y,
                dx,
                dy,
                max_range,
            })
            .collect();
        let mut out = vec![None; queries.len()];
        group.bench_function("skipping_walker_batched", |b| {
            b.iter(|| {
                caster.cast_many(&queries, &mut out);
                black_box(out[0])
            })
        });
        group.bench_function("cell_by_cell_walk", |b| {
            b.iter(|| {
                let mut sum = 0.0;
                for &(x, y, dx, dy) in &rays {
                    sum += caster
                        .cast_cell_by_cell(x, y, dx, dy, max_range)
                        .unwrap_or(max_range);
                }
                black_box(sum)
            })
        });
        group.bench_function("parry2d_compound", |b| {
            b.iter(|| {
                let mut sum = 0.0f32;
                for &(x, y, dx, dy) in &rays {
                    let ray = Ray::new(
                        Vector::new(x as f32, y as f32),
                        Vector::new(dx as f32, dy as f32),
                    );
                    sum += compound
                        .cast_local_ray(&ray, max_range as f32, true)
                        .unwrap_or(max_range as f32);
                }
                black_box(sum)
            })
        });
        group.finish();
    }
    bench_scans(&caster, &rays);
}

/// Scans as the lidar casts them: 360 beams over the full circle from each of 100 random
/// free points, 8 m range. Neighbouring beams take about as many steps, which is what the SIMD
/// walker's lanes are laid out for; the portable walker beside it in the same run.
fn bench_scans(caster: &RayCaster, origins: &[(f64, f64, f64, f64)]) {
    let scans: Vec<Vec<RayQuery>> = origins
        .iter()
        .take(100)
        .map(|&(x, y, dx, dy)| {
            let heading = dy.atan2(dx);
            (0..360)
                .map(|b| {
                    let a = heading + b as f64 * std::f64::consts::TAU / 360.0;
                    RayQuery {
                        x,
                        y,
                        dx: a.cos(),
                        dy: a.sin(),
                        max_range: 8.0,
                    }
                })
                .collect()
        })
        .collect();
    let mut c = Criterion::default()
        .sample_size(20)
        .measurement_time(std::time::Duration::from_secs(2))
        .warm_up_time(std::time::Duration::from_millis(500));
    let mut group = c.benchmark_group("raycast_scans_360_beams_8m");
    group.throughput(Throughput::Elements(36_000));
    let mut out = vec![None; 360];
    group.bench_function("cast_many", |b| {
        b.iter(|| {
            for scan in &scans {
                caster.cast_many(scan, &mut out);
            }
            black_box(out[0])
        })
    });
    group.bench_function("cast_many_scalar", |b| {
        b.iter(|| {
            for scan in &scans {
                caster.cast_many_scalar(scan, &mut out);
            }
            black_box(out[0])
        })
    });
    group.finish();
}

criterion_group! {
    name = benches;
    config = Criterion::default().sample_size(20).measurement_time(std::time::Duration::from_secs(2)).warm_up_time(std::time::Duration::from_millis(500));
    targets = bench_raycast
}
criterion_main!(benches);
