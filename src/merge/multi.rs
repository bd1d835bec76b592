//! Many maps into one consistent set: pairwise alignments become a tree rooted at map 0 through the
//! most reliable pairs (a maximum spanning tree by score, Kruskal), so that chains work (0↔1 and
//! 1↔2 place 2 relative to 0); every aligned pair left out of the tree closes a loop, which is
//! checked against the tree's composed transform.

use super::align::Alignment;
use crate::pose::{Pose2, angle_distance, xy_theta};
use serde::Serialize;

/// An aligned pair: `transform` is the pose of map `b`'s frame in map `a`'s frame.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PairEdge {
    /// First map.
    pub a: usize,
    /// Second map.
    pub b: usize,
    /// Pose of b's frame in a's frame.
    pub transform: Pose2,
    /// How reliable (the alignment's score).
    pub score: f64,
}

/// A loop's check.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct LoopCheck {
    /// First map of the closing pair.
    pub a: usize,
    /// Second map.
    pub b: usize,
    /// Translation disagreement between the pair and the tree (m).
    pub translation_error_m: f64,
    /// Rotation disagreement (degrees).
    pub rotation_error_deg: f64,
    /// Within tolerance.
    pub consistent: bool,
}

/// Where each map joined.
#[derive(Debug, Clone, PartialEq)]
pub struct Joined {
    /// Pose of map i's frame in map 0's frame, for the maps joined to map 0.
    pub poses: Vec<Option<Pose2>>,
    /// Through which map each joined (its parent in the tree; `None` for map 0 and the others).
    pub parent: Vec<Option<usize>>,
    /// Loops closed by pairs outside the tree.
    pub loops: Vec<LoopCheck>,
}

/// The edges of the aligned pairs among `alignments` (each indexed by (a, b), a < b).
pub fn edges<'a>(
    alignments: impl IntoIterator<Item = (&'a (usize, usize), &'a Alignment)>,
) -> Vec<PairEdge> {
    alignments
        .into_iter()
        .filter_map(|((a, b), al)| {
            al.transform().map(|t| PairEdge {
                a: *a,
                b: *b,
                transform: t,
                score: al.hypotheses[0].score,
            })
        })
        .collect()
}

/// Joins `n` maps through `edges`; loops within `tolerance_m` and `tolerance_rad` are consistent.
pub fn join(n: usize, edges: &[PairEdge], tolerance_m: f64, tolerance_rad: f64) -> Joined {
    let mut order: Vec<&PairEdge> = edges.iter().collect();
    order.sort_by(|x, y| y.score.total_cmp(&x.score));
    let mut component: Vec<usize> = (0..n).collect();
    fn root(c: &mut [usize], i: usize) -> usize {
        let mut r = i;
        while c[r] != r {
            r = c[r];
        }
        c[i] = r;
        r
    }
    let mut tree: Vec<&PairEdge> = Vec::new();
    let mut spare: Vec<&PairEdge> = Vec::new();
    for e in order {
        let (ra, rb) = (root(&mut component, e.a), root(&mut component, e.b));
        if ra == rb {
            spare.push(e);
        } else {
            component[ra] = rb;
            tree.push(e);
        }
    }
    let mut poses: Vec<Option<Pose2>> = vec![None; n];
    let mut parent = vec![None; n];
    if n > 0 {
        poses[0] = Some(Pose2::identity());
    }
    // Breadth first from map 0 over the tree.
    let mut frontier = vec![0usize];
    while let Some(i) = frontier.pop() {
        let pi = poses[i].expect("frontier maps are placed");
        for e in &tree {
            let (j, t) = if e.a == i {
                (e.b, e.transform)
            } else if e.b == i {
                (e.a, e.transform.inverse())
            } else {
                continue;
            };
            if poses[j].is_none() {
                poses[j] = Some(pi * t);
                parent[j] = Some(i);
                frontier.push(j);
            }
        }
    }
    let loops = spare
        .iter()
        .filter_map(|e| {
            let (pa, pb) = (poses[e.a]?, poses[e.b]?);
            let tree_says = pa.inverse() * pb;
            let diff = tree_says.inverse() * e.transform;
            let (x, y, th) = xy_theta(&diff);
            let translation_error_m = x.hypot(y);
            let rotation = angle_distance(th, 0.0);
            Some(LoopCheck {
                a: e.a,
                b: e.b,
                translation_error_m,
                rotation_error_deg: rotation.to_degrees(),
                consistent: translation_error_m <= tolerance_m && rotation <= tolerance_rad,
            })
        })
        .collect();
    Joined {
        poses,
        parent,
        loops,
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::pose::pose;

    fn edge(a: usize, b: usize, t: Pose2, score: f64) -> PairEdge {
        PairEdge {
            a,
            b,
            transform: t,
            score,
        }
    }

    #[test]
    fn a_chain_places_the_last_map_relative_to_the_first() {
        let t01 = pose(1.0, 0.0, 0.5);
        let t12 = pose(0.0, 2.0, -1.0);
        let j = join(3, &[edge(0, 1, t01, 10.0), edge(1, 2, t12, 8.0)], 0.1, 0.05);
        let p2 = j.poses[2].unwrap();
        let expected = t01 * t12;
        assert!((p2.translation.vector - expected.translation.vector).norm() < 1e-12);
        assert_eq!(j.parent[2], Some(1));
        assert!(j.loops.is_empty());
    }

    #[test]
    fn the_weakest_pair_closes_the_loop_and_is_checked() {
        let t01 = pose(1.0, 0.0, 0.5);
        let t12 = pose(0.0, 2.0, -1.0);
        let good = t01 * t12;
        let bad = pose(3.0, 3.0, 1.0);
        for (t02, consistent) in [(good, true), (bad, false)] {
            let j = join(
                3,
                &[
                    edge(0, 1, t01, 10.0),
                    edge(1, 2, t12, 8.0),
                    edge(0, 2, t02, 1.0),
                ],
                0.1,
                0.05,
            );
            assert_eq!(j.loops.len(), 1);
            assert_eq!(j.loops[0].consistent, consistent);
            // The tree uses the two reliable pairs.
            assert_eq!(j.parent[2], Some(1));
        }
    }

    #[test]
    fn maps_without_a_path_to_map_0_stay_out() {
        let j = join(
            4,
            &[
                edge(0, 1, pose(1.0, 0.0, 0.0), 1.0),
                edge(2, 3, pose(0.0, 1.0, 0.0), 1.0),
            ],
            0.1,
            0.05,
        );
        assert!(j.poses[1].is_some());
        assert!(j.poses[2].is_none() && j.poses[3].is_none());
    }
}
