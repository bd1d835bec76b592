//! A merging robot's (or the server's) memory of its maps: every pair is aligned by the merge
//! engine, each pair's transform goes through temporal validation, and the maps join through the
//! valid pairs only (placed, not fused: the caller fuses what the maps stand for). A pair is
//! aligned again only when one of its maps has changed what the engine reads (the state of a
//! cell, not merely its log-odds: a robot standing still keeps inserting scans into a map that
//! no longer changes); a pair that is already valid is re-estimated by a local search around its
//! transform.

use crate::grid::OccupancyGrid;
use crate::merge::align::{PreparedMaps, align_near_prepared, align_prepared, cell_sizes};
use crate::merge::multi::{PairEdge, join};
use crate::merge::temporal::{PairState, PairValidator, TemporalOptions};
use crate::merge::{AlignOptions, Alignment};
use crate::pose::Pose2;
use crate::pose::xy_theta;
use std::collections::BTreeMap;
use std::hash::{DefaultHasher, Hash, Hasher};
use std::time::Instant;

/// A map to merge: whose it is (a robot index).
#[derive(Debug, Clone, Copy)]
pub struct MapSource<'a> {
    /// The robot whose map frame it is in.
    pub owner: usize,
    /// The map.
    pub map: &'a OccupancyGrid,
}

/// What the aligner reads of a map, hashed: its geometry and the state of every cell.
fn fingerprint(map: &OccupancyGrid) -> u64 {
    let g = map.geometry();
    let mut h = DefaultHasher::new();
    (g.width(), g.height()).hash(&mut h);
    let (x, y, theta) = xy_theta(g.origin());
    for v in [g.resolution(), x, y, theta] {
        v.to_bits().hash(&mut h);
    }
    // One write of all the states: a hasher call per cell cost more than the hashing.
    let states: Vec<u8> = (0..g.len()).map(|i| map.state(i) as u8).collect();
    h.write(&states);
    h.finish()
}

/// One pair in one round: what the engine found and what the pair's validation made of it.
#[derive(Debug, Clone)]
pub struct PairRound {
    /// Owner of the first map (the lower robot index).
    pub a: usize,
    /// Owner of the second.
    pub b: usize,
    /// The alignment (pose of b's frame in a's), fresh or remembered.
    pub alignment: Alignment,
    /// Whether it was aligned in this round (false: neither map changed).
    pub realigned: bool,
    /// Whether a rendezvous hint seeded the search.
    pub hinted: bool,
    /// Pending or valid after this round.
    pub state: PairState,
    /// The validated transform, once valid.
    pub transform: Option<Pose2>,
    /// Alignment time (ms; 0 when not realigned).
    pub millis: f64,
}

/// The outcome of one merge round.
#[derive(Debug, Clone)]
pub struct MergeRound {
    /// Every pair of sources.
    pub pairs: Vec<PairRound>,
    /// Pose of each source's frame in the first source's frame, for those joined to it.
    pub poses: Vec<Option<Pose2>>,
}

/// A pair's standing.
#[derive(Debug, Clone, Copy)]
pub struct PairStatus<'a> {
    /// Owner of the first map.
    pub a: usize,
    /// Owner of the second.
    pub b: usize,
    /// Pending or valid.
    pub state: PairState,
    /// The validated transform (pose of b's frame in a's).
    pub transform: Option<Pose2>,
    /// The latest alignment.
    pub last: &'a Alignment,
}

/// One pair's alignment to run: B's frame in A's, near a valid transform or by a global search.
#[derive(Debug, Clone)]
pub struct AlignJob<'a> {
    a: &'a OccupancyGrid,
    b: &'a OccupancyGrid,
    /// The maps' fingerprints: what their preparations are shared by (see [`PreparedMaps`]).
    versions: (u64, u64),
    options: AlignOptions,
    /// The pair's valid transform: only its neighbourhood is searched.
    near: Option<Pose2>,
    /// A rendezvous hint for the global search.
    hint: Option<Pose2>,
}

impl AlignJob<'_> {
    /// How costly the job is likely to be, for scheduling: a re-estimation near a valid
    /// transform (0), a search around a rendezvous hint (1), a global search (2).
    pub fn cost_class(&self) -> u8 {
        match (self.near.is_some(), self.hint.is_some()) {
            (true, _) => 0,
            (false, true) => 1,
            (false, false) => 2,
        }
    }

    /// The alignment and its time (ms), the maps' preparations taken from (or left in)
    /// `prepared`.
    pub fn run(&self, prepared: &PreparedMaps) -> (Alignment, f64) {
        let started = Instant::now();
        let sizes = cell_sizes(self.a, self.b, &self.options);
        let (a, b) = crate::parallel::join(
            || prepared.get(self.a, self.versions.0, sizes),
            || prepared.get(self.b, self.versions.1, sizes),
        );
        let alignment = match &self.near {
            Some(t) => align_near_prepared(&a, &b, &self.options, t),
            None => align_prepared(&a, &b, &self.options, self.hint),
        };
        (alignment, started.elapsed().as_secs_f64() * 1e3)
    }
}

/// One pair of a round: its owners, its maps' fingerprints, and its job if it must be aligned.
#[derive(Debug, Clone, Copy)]
struct PlannedPair {
    key: (usize, usize),
    versions: (u64, u64),
    job: Option<usize>,
}

/// A round's work, from [`MapMerger::plan`]: each pair and the alignments to run.
#[derive(Debug, Clone)]
pub struct RoundPlan<'a> {
    pairs: Vec<PlannedPair>,
    /// The alignments to run, for [`MapMerger::apply`] in this order.
    pub jobs: Vec<AlignJob<'a>>,
}

#[derive(Debug, Clone)]
struct PairMemory {
    validator: PairValidator,
    versions: (u64, u64),
    last: Alignment,
}

/// See the module doc.
#[derive(Debug, Clone)]
pub struct MapMerger {
    align: AlignOptions,
    temporal: TemporalOptions,
    pairs: BTreeMap<(usize, usize), PairMemory>,
}

impl MapMerger {
    /// A merger with no history.
    pub fn new(align: AlignOptions, temporal: TemporalOptions) -> Self {
        Self {
            align,
            temporal,
            pairs: BTreeMap::new(),
        }
    }

    /// Aligns the pairs of `sources` that changed, updates their validation, and joins every
    /// source to `sources[0]` through the valid pairs. `hint(a, b)` may suggest the pose of b's
    /// frame in a's (owners, a < b). The alignments run in parallel ([`crate::parallel`]).
    pub fn merge(
        &mut self,
        sources: &[MapSource],
        hint: &dyn Fn(usize, usize) -> Option<Pose2>,
    ) -> MergeRound {
        let plan = self.plan(sources, hint);
        let prepared = PreparedMaps::default();
        let done = crate::parallel::map_costliest_first(&plan.jobs, AlignJob::cost_class, |job| {
            job.run(&prepared)
        });
        self.apply(sources, plan, done)
    }

    /// What a round over `sources` must align: every pair whose maps changed since its last
    /// alignment, each pair in the order [`Self::merge`] reports them.
    pub fn plan<'a>(
        &self,
        sources: &[MapSource<'a>],
        hint: &dyn Fn(usize, usize) -> Option<Pose2>,
    ) -> RoundPlan<'a> {
        let prints: Vec<u64> = sources.iter().map(|s| fingerprint(s.map)).collect();
        let mut plan = RoundPlan {
            pairs: Vec::new(),
            jobs: Vec::new(),
        };
        for i in 0..sources.len() {
            for j in i + 1..sources.len() {
                let (lo, hi) = if sources[i].owner < sources[j].owner {
                    (i, j)
                } else {
                    (j, i)
                };
                let (a, b) = (&sources[lo], &sources[hi]);
                let key = (a.owner, b.owner);
                let versions = (prints[lo], prints[hi]);
                let memory = self.pairs.get(&key);
                if memory.is_some_and(|m| m.versions == versions) {
                    plan.pairs.push(PlannedPair {
                        key,
                        versions,
                        job: None,
                    });
                    continue;
                }
                let valid = memory.and_then(|m| m.validator.transform());
                // A valid pair is tracked from its own transform: a hint would add nothing.
                let suggested = valid.is_none().then(|| hint(a.owner, b.owner)).flatten();
                plan.pairs.push(PlannedPair {
                    key,
                    versions,
                    job: Some(plan.jobs.len()),
                });
                plan.jobs.push(AlignJob {
                    a: a.map,
                    b: b.map,
                    versions,
                    options: self.align,
                    near: valid,
                    hint: suggested,
                });
            }
        }
        plan
    }

    /// Takes the alignments of `plan`'s jobs (`done`, in the jobs' order) into the pairs'
    /// validation, and joins `sources` (those `plan` was made of) through the valid pairs.
    pub fn apply(
        &mut self,
        sources: &[MapSource],
        plan: RoundPlan,
        done: Vec<(Alignment, f64)>,
    ) -> MergeRound {
        let mut done: Vec<Option<(Alignment, f64)>> = done.into_iter().map(Some).collect();
        let mut pairs = Vec::with_capacity(plan.pairs.len());
        for PlannedPair { key, versions, job } in plan.pairs {
            let (a, b) = key;
            let Some((alignment, millis)) = job.and_then(|k| done[k].take()) else {
                let m = &self.pairs[&key];
                pairs.push(PairRound {
                    a,
                    b,
                    alignment: m.last.clone(),
                    realigned: false,
                    hinted: false,
                    state: m.validator.state(),
                    transform: m.validator.transform(),
                    millis: 0.0,
                });
                continue;
            };
            let hinted = job.is_some_and(|k| plan.jobs[k].hint.is_some());
            let temporal = self.temporal;
            let memory = self.pairs.entry(key).or_insert_with(|| PairMemory {
                validator: PairValidator::new(temporal),
                versions,
                last: alignment.clone(),
            });
            memory.versions = versions;
            memory.last = alignment.clone();
            let state = memory.validator.update(alignment.transform());
            pairs.push(PairRound {
                a,
                b,
                alignment,
                realigned: true,
                hinted,
                state,
                transform: memory.validator.transform(),
                millis,
            });
        }
        MergeRound {
            poses: self.join_valid(sources),
            pairs,
        }
    }

    /// Where each of `sources` joins the first through the valid pairs (no alignment): the pose
    /// of its frame in the first's.
    pub fn join_valid(&self, sources: &[MapSource]) -> Vec<Option<Pose2>> {
        let mut edges = Vec::new();
        for i in 0..sources.len() {
            for j in i + 1..sources.len() {
                let (oi, oj) = (sources[i].owner, sources[j].owner);
                let key = (oi.min(oj), oi.max(oj));
                let Some(m) = self.pairs.get(&key) else {
                    continue;
                };
                let Some(t) = m.validator.transform() else {
                    continue;
                };
                edges.push(PairEdge {
                    a: i,
                    b: j,
                    transform: if oi < oj { t } else { t.inverse() },
                    score: m.last.hypotheses.first().map_or(0.0, |h| h.score),
                });
            }
        }
        join(sources.len(), &edges, 0.2, 2f64.to_radians()).poses
    }

    /// Every pair seen so far.
    pub fn states(&self) -> Vec<PairStatus<'_>> {
        self.pairs
            .iter()
            .map(|(&(a, b), m)| PairStatus {
                a,
                b,
                state: m.validator.state(),
                transform: m.validator.transform(),
                last: &m.last,
            })
            .collect()
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::grid::{CellState, GridGeometry};
    use crate::merge::temporal::TemporalOptions;
    use crate::pose::pose;

    /// A 6 × 5 m room at 0.05 m with an L-shaped wall inside, its frame shifted by `at`.
    fn room(at: (f64, f64)) -> OccupancyGrid {
        let g = GridGeometry::new(0.05, pose(at.0, at.1, 0.0), 130, 110).unwrap();
        let mut states = vec![CellState::Unknown; g.len()];
        for r in 5..105 {
            for c in 5..125 {
                let wall = r == 5 || r == 104 || c == 5 || c == 124;
                let inner =
                    (c == 40 && (30..80).contains(&r)) || (r == 30 && (40..90).contains(&c));
                states[g.index(c, r)] = if wall || inner {
                    CellState::Occupied
                } else {
                    CellState::Free
                };
            }
        }
        OccupancyGrid::from_states(g, &states)
    }

    #[test]
    fn a_pair_is_aligned_again_only_when_a_cell_changes_state() {
        let temporal = TemporalOptions {
            max_dtheta: 0.05,
            max_dx: 0.2,
            max_dy: 0.2,
        };
        let mut merger = MapMerger::new(AlignOptions::default(), temporal);
        let a = room((0.0, 0.0));
        let mut b = room((1.0, -0.5));
        let no_hint = |_: usize, _: usize| None;
        let round = |merger: &mut MapMerger, b: &OccupancyGrid| {
            let sources = [
                MapSource { owner: 0, map: &a },
                MapSource { owner: 1, map: b },
            ];
            merger.merge(&sources, &no_hint).pairs[0].clone()
        };
        let first = round(&mut merger, &b);
        assert!(first.realigned);
        let t = first.alignment.transform().expect("the room aligns");
        let (x, y, _) = xy_theta(&t);
        // B's frame lies where A's room corner is, less B's own offset of the room.
        assert!((x + 1.0).abs() < 0.05 && (y - 0.5).abs() < 0.05, "{x} {y}");
        // More evidence for what B already believed: its cells keep their states.
        for l in b.log_odds_mut().iter_mut() {
            *l *= 1.5;
        }
        assert!(!round(&mut merger, &b).realigned);
        // One cell learnt: B has changed.
        let g = *b.geometry();
        b.log_odds_mut()[g.index(2, 2)] = 3.0;
        let third = round(&mut merger, &b);
        assert!(third.realigned);
        assert_eq!(third.state, PairState::Valid);
    }
}
