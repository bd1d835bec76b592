//! A merging robot's (or the server's) memory of its maps: every pair is aligned by the merge
//! engine, each pair's transform goes through temporal validation, and the maps join through the
//! valid pairs only (placed, not fused: the caller fuses what the maps stand for). Pairs whose maps have not changed since their last alignment are not aligned
//! again; a pair that is already valid is re-estimated by a local search around its transform.

use crate::grid::OccupancyGrid;
use crate::merge::multi::{PairEdge, join};
use crate::merge::temporal::{PairState, PairValidator, TemporalOptions};
use crate::merge::{AlignOptions, Alignment, align, align::align_near};
use crate::pose::Pose2;
use std::collections::BTreeMap;
use std::time::Instant;

/// A map to merge: whose it is (a robot index), and its version (a new version is realigned).
#[derive(Debug, Clone, Copy)]
pub struct MapSource<'a> {
    /// The robot whose map frame it is in.
    pub owner: usize,
    /// The map.
    pub map: &'a OccupancyGrid,
    /// Changes whenever the map does.
    pub version: u64,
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
    /// frame in a's (owners, a < b).
    pub fn merge(
        &mut self,
        sources: &[MapSource],
        hint: &dyn Fn(usize, usize) -> Option<Pose2>,
    ) -> MergeRound {
        let mut pairs = Vec::new();
        for i in 0..sources.len() {
            for j in i + 1..sources.len() {
                let (lo, hi) = if sources[i].owner < sources[j].owner {
                    (&sources[i], &sources[j])
                } else {
                    (&sources[j], &sources[i])
                };
                pairs.push(self.update_pair(lo, hi, hint));
            }
        }
        MergeRound {
            poses: self.join_valid(sources),
            pairs,
        }
    }

    fn update_pair(
        &mut self,
        a: &MapSource,
        b: &MapSource,
        hint: &dyn Fn(usize, usize) -> Option<Pose2>,
    ) -> PairRound {
        let key = (a.owner, b.owner);
        let versions = (a.version, b.version);
        if let Some(m) = self.pairs.get(&key)
            && m.versions == versions
        {
            return PairRound {
                a: a.owner,
                b: b.owner,
                alignment: m.last.clone(),
                realigned: false,
                hinted: false,
                state: m.validator.state(),
                transform: m.validator.transform(),
                millis: 0.0,
            };
        }
        let started = Instant::now();
        let valid = self.pairs.get(&key).and_then(|m| m.validator.transform());
        // A valid pair is tracked from its own transform: a hint would add nothing.
        let suggested = valid.is_none().then(|| hint(a.owner, b.owner)).flatten();
        let alignment = match valid {
            Some(t) => align_near(a.map, b.map, &self.align, &t),
            None => align(a.map, b.map, &self.align, suggested),
        };
        let millis = started.elapsed().as_secs_f64() * 1e3;
        let temporal = self.temporal;
        let memory = self.pairs.entry(key).or_insert_with(|| PairMemory {
            validator: PairValidator::new(temporal),
            versions,
            last: alignment.clone(),
        });
        memory.versions = versions;
        memory.last = alignment.clone();
        let state = memory.validator.update(alignment.transform());
        PairRound {
            a: a.owner,
            b: b.owner,
            alignment,
            realigned: true,
            hinted: suggested.is_some(),
            state,
            transform: memory.validator.transform(),
            millis,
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
