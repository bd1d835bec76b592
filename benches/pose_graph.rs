//! Pose-graph optimisation time against the graph's size: a random walk of 0.5 m steps inside a
//! 40 × 20 m building (the shared logs' scan spacing), each step a chain constraint, and a loop
//! closure from every tenth pose to an earlier one within 1 m of it. The baseline is the smallest
//! graph; the others read as ratios to it (linear growth would be 2×, 4×, 8×).

use criterion::{BenchmarkId, Criterion, criterion_group, criterion_main};
use mrmap::pose::{Pose2, pose};
use mrmap::slam::pose_graph::{Constraint, OptimizerOptions, PoseGraph};
use rand::{RngExt, SeedableRng};
use std::hint::black_box;

/// The graph of `n` poses, its initial estimate drifted by a small heading bias.
fn building_graph(n: usize) -> PoseGraph {
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(n as u64);
    let mut truth = vec![Pose2::identity()];
    for _ in 1..n {
        let last = *truth.last().unwrap();
        let mut next = last * pose(0.5, 0.0, rng.random_range(-0.6..0.6));
        next.translation.vector.x = next.translation.vector.x.clamp(0.0, 40.0);
        next.translation.vector.y = next.translation.vector.y.clamp(-10.0, 10.0);
        truth.push(next);
    }
    let mut graph = PoseGraph::new();
    let mut estimate = truth[0];
    graph.add_node(&estimate);
    for k in 1..n {
        let step = truth[k - 1].inverse() * truth[k];
        estimate = estimate * step * pose(0.0, 0.0, 0.002);
        graph.add_node(&estimate);
        graph.add_constraint(Constraint::with_sigmas(k - 1, k, step, 0.02, 0.01, false));
    }
    for k in (30..n).step_by(10) {
        let here = truth[k].translation.vector;
        if let Some(j) = (0..k - 30).find(|&j| (truth[j].translation.vector - here).norm() < 1.0) {
            let seen = truth[j].inverse() * truth[k];
            graph.add_constraint(Constraint::with_sigmas(j, k, seen, 0.05, 0.02, true));
        }
    }
    graph
}

fn optimise(c: &mut Criterion) {
    let mut group = c.benchmark_group("pose_graph_optimise");
    group.sample_size(10);
    for n in [250usize, 500, 1000, 2000] {
        let graph = building_graph(n);
        group.bench_with_input(BenchmarkId::from_parameter(n), &graph, |b, graph| {
            b.iter(|| {
                let mut g = graph.clone();
                black_box(g.optimize(&OptimizerOptions::default()))
            })
        });
    }
    group.finish();
}

criterion_group!(benches, optimise);
criterion_main!(benches);
