//! Map exchange between robots: the policies of the seed (a centralized server at a rate, or
//! peers sending to each other every T seconds), over links whose quality falls with distance and
//! walls. Every merge goes through the merge engine and temporal validation ([`merger`]).
//!
//! A peer's merged map is its own SLAM map fused with the latest map of each teammate whose
//! transform is valid; that merged map is what it sends next, so knowledge spreads along chains
//! (robot_0 ↔ robot_1, then robot_1 ↔ robot_2 gives robot_2 all three). The robot's SLAM keeps
//! localising in its own map, so a wrong merge can never corrupt its pose estimate.

pub mod events;
pub mod hints;
pub mod link;
pub mod merger;
pub mod message;

pub use events::Event;
pub use link::{LinkModel, LinkState};
pub use merger::{MapMerger, MapSource, MergeRound};
pub use message::{MapMessage, Part};

use crate::grid::OccupancyGrid;
use crate::grid::resample::PlacedGrid;
use crate::merge::temporal::TemporalOptions;
use crate::merge::{AlignOptions, FusionRule, fuse};
use crate::pose::Pose2;
use crate::robot::{RobotAgent, Sighting};
use crate::scenario::{ExchangePolicy, ExchangeSpec};
use crate::slam::TrajectoryPoint;
use crate::world::World;
use nalgebra::Point2;
use std::collections::{BTreeMap, BTreeSet};

/// Who merges.
#[derive(Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord)]
pub enum MergerId {
    /// A robot, merging for itself (peer policy).
    Robot(usize),
    /// The centralized server.
    Server,
}

/// What the radio needs of the truth: the world's walls and where the robots are.
#[derive(Debug, Clone, Copy)]
pub struct Channel<'a> {
    /// The world.
    pub world: &'a World,
    /// True positions of the robots.
    pub positions: &'a [Point2<f64>],
}

/// A merger's merged map: its sources (the merger's own first), where each joined, the
/// partial maps they stand for, and the fusion of those.
#[derive(Debug, Clone)]
pub struct MergedView {
    /// Owner of each source.
    pub owners: Vec<usize>,
    /// Pose of each source's frame in the first's, for those joined.
    pub poses: Vec<Option<Pose2>>,
    /// Robots whose partial maps it holds, in index order.
    pub contributors: Vec<usize>,
    /// The partial maps it holds, placed in the first source's frame.
    pub parts: Vec<Part>,
    /// Those fused, in the first source's frame.
    pub fused: OccupancyGrid,
}

/// A merge made public.
#[derive(Debug, Clone)]
pub struct Published {
    /// Who merged.
    pub by: MergerId,
    /// When (s).
    pub time: f64,
    /// The sources as aligned (each in its owner's map frame): the merger's own map, then each
    /// received message's parts fused.
    pub sources: Vec<OccupancyGrid>,
    /// The merged map.
    pub view: MergedView,
    /// The round's pairs.
    pub round: MergeRound,
}

#[derive(Debug, Clone)]
struct Received {
    message: MapMessage,
    /// Its parts fused in the sender's frame: what the receiver aligns its own map with.
    fused: OccupancyGrid,
}

#[derive(Debug, Clone)]
struct Mergeable {
    inbox: BTreeMap<usize, Received>,
    merger: MapMerger,
    dirty: bool,
    /// The robot's own map cropped to its known cells, and the scan count it is of.
    own: Option<(u64, OccupancyGrid)>,
}

/// The exchange of a run.
#[derive(Debug, Clone)]
pub struct Exchange {
    spec: ExchangeSpec,
    names: Vec<String>,
    resolutions: Vec<f64>,
    link: LinkModel,
    next_round: f64,
    in_flight: Vec<MapMessage>,
    sequence: Vec<u64>,
    peers: Vec<Mergeable>,
    server: Mergeable,
    events: Vec<Event>,
    sightings_seen: Vec<usize>,
    met: BTreeSet<(usize, usize)>,
}

/// The server's name in events.
pub const SERVER: &str = events::SERVER_NAME;

impl Exchange {
    /// The exchange of robots `names` whose maps have cells of `resolutions`.
    pub fn new(spec: ExchangeSpec, names: Vec<String>, resolutions: Vec<f64>) -> Self {
        let temporal = TemporalOptions {
            max_dtheta: spec.validation.max_rotation_deg.to_radians(),
            max_dx: spec.validation.max_translation_m,
            max_dy: spec.validation.max_translation_m,
        };
        let mergeable = || Mergeable {
            inbox: BTreeMap::new(),
            merger: MapMerger::new(AlignOptions::default(), temporal),
            dirty: false,
            own: None,
        };
        let n = names.len();
        Self {
            spec,
            link: LinkModel::new(spec.link),
            names,
            resolutions,
            next_round: spec.policy.period_s(),
            in_flight: Vec::new(),
            sequence: vec![0; n],
            peers: (0..n).map(|_| mergeable()).collect(),
            server: mergeable(),
            events: Vec::new(),
            sightings_seen: vec![0; n],
            met: BTreeSet::new(),
        }
    }

    /// The policy.
    pub fn policy(&self) -> ExchangePolicy {
        self.spec.policy
    }

    /// How merged maps combine cells.
    pub fn fusion(&self) -> FusionRule {
        self.spec.fusion
    }

    /// Everything that happened so far.
    pub fn events(&self) -> &[Event] {
        &self.events
    }

    /// One simulation step at `time`: deliveries, the round's sends if one is due, and the merges
    /// of whoever received something.
    pub fn tick(&mut self, time: f64, robots: &[RobotAgent], channel: &Channel) -> Vec<Published> {
        self.note_sightings(time, robots);
        self.deliver(time, channel);
        // A microsecond of slack: a round falls on the step whose clock reads its time.
        if time + 1e-6 >= self.next_round {
            self.next_round += self.spec.policy.period_s();
            self.refresh_own_maps(robots);
            self.send_round(time, robots, channel);
        }
        if self.peers.iter().any(|p| p.dirty) || self.server.dirty {
            self.refresh_own_maps(robots);
        }
        let mut published = Vec::new();
        match self.spec.policy {
            ExchangePolicy::None => {}
            ExchangePolicy::Peer { .. } => {
                // One merge per round: once the round's last message to it has arrived.
                let ready: Vec<MergerId> = (0..robots.len())
                    .filter(|&i| {
                        self.peers[i].dirty && !self.in_flight.iter().any(|m| m.to == Some(i))
                    })
                    .map(MergerId::Robot)
                    .collect();
                if !ready.is_empty() {
                    published.extend(self.merge_at(time, &ready, robots));
                }
            }
            ExchangePolicy::Centralized { .. } => {
                let waiting = self.in_flight.iter().any(|m| m.to.is_none());
                if self.server.dirty && !waiting {
                    published.extend(self.merge_at(time, &[MergerId::Server], robots));
                }
            }
        }
        published
    }

    /// Each robot's own map cropped to what it knows: smaller messages, faster alignment.
    fn refresh_own_maps(&mut self, robots: &[RobotAgent]) {
        if matches!(self.spec.policy, ExchangePolicy::None) {
            return;
        }
        for (i, r) in robots.iter().enumerate() {
            let stale = self.peers[i]
                .own
                .as_ref()
                .is_none_or(|(version, _)| *version != r.scans());
            if stale && let Some(map) = r.slam().map() {
                self.peers[i].own = Some((r.scans(), map.cropped(2)));
            }
        }
    }

    fn note_sightings(&mut self, time: f64, robots: &[RobotAgent]) {
        for (i, r) in robots.iter().enumerate() {
            let all = r.sightings();
            for s in &all[self.sightings_seen[i]..] {
                if self.met.insert((i, s.teammate)) {
                    self.events.push(Event::FirstSighting {
                        time,
                        robot: self.names[i].clone(),
                        teammate: self.names[s.teammate].clone(),
                        range_m: s.relative.translation.vector.norm(),
                    });
                }
            }
            self.sightings_seen[i] = all.len();
        }
    }

    fn receiver_name(&self, to: Option<usize>) -> String {
        to.map_or(SERVER.to_string(), |j| self.names[j].clone())
    }

    /// The link from robot `from` to `to` (a robot, or the server).
    fn link_state(&self, from: usize, to: Option<usize>, channel: &Channel) -> LinkState {
        let a = channel.positions[from];
        match to {
            Some(j) => self.link.between(channel.world, &a, &channel.positions[j]),
            None => match self.spec.link.server {
                Some([x, y]) => self.link.between(channel.world, &a, &Point2::new(x, y)),
                None => LinkState {
                    distance_m: 0.0,
                    walls: 0,
                    quality: 1.0,
                    up: true,
                },
            },
        }
    }

    fn deliver(&mut self, time: f64, channel: &Channel) {
        let (due, later): (Vec<MapMessage>, Vec<MapMessage>) = std::mem::take(&mut self.in_flight)
            .into_iter()
            .partition(|m| m.arrives_at <= time + 1e-9);
        self.in_flight = later;
        for m in due {
            let link = self.link_state(m.from, m.to, channel);
            let (from, to) = (self.names[m.from].clone(), self.receiver_name(m.to));
            if !link.up {
                self.events.push(Event::Failure {
                    time,
                    from,
                    to,
                    reason: format!(
                        "link lost during the transfer (quality {:.2} below {:.2})",
                        link.quality, self.spec.link.threshold
                    ),
                    quality: link.quality,
                });
                continue;
            }
            self.events.push(Event::Receive {
                time,
                from,
                to,
                sequence: m.sequence,
                bytes: m.bytes,
            });
            let resolution = self.resolutions[m.from];
            let target = match m.to {
                Some(j) => &mut self.peers[j],
                None => &mut self.server,
            };
            let newer = target
                .inbox
                .get(&m.from)
                .is_none_or(|old| old.message.sequence < m.sequence);
            if newer {
                let placed: Vec<PlacedGrid> = m
                    .parts
                    .iter()
                    .map(|p| PlacedGrid {
                        grid: &p.map,
                        pose: p.pose,
                    })
                    .collect();
                let Some(fused) = fuse(&placed, resolution, self.spec.fusion) else {
                    continue;
                };
                target.inbox.insert(m.from, Received { message: m, fused });
                target.dirty = true;
            }
        }
    }

    fn send_round(&mut self, time: f64, robots: &[RobotAgent], channel: &Channel) {
        for (i, r) in robots.iter().enumerate() {
            let receivers: Vec<Option<usize>> = match self.spec.policy {
                ExchangePolicy::None => Vec::new(),
                ExchangePolicy::Centralized { .. } => vec![None],
                ExchangePolicy::Peer { .. } => {
                    (0..robots.len()).filter(|&j| j != i).map(Some).collect()
                }
            };
            let parts = match self.spec.policy {
                ExchangePolicy::Peer { .. } => match self.view_of(MergerId::Robot(i), robots, None)
                {
                    Some(v) => v.parts,
                    None => continue,
                },
                _ => match &self.peers[i].own {
                    Some((version, map)) => vec![Part {
                        owner: i,
                        version: *version,
                        pose: Pose2::identity(),
                        map: map.clone(),
                    }],
                    None => continue,
                },
            };
            let mut bytes = 0;
            let mut decoded = Vec::with_capacity(parts.len());
            for p in parts {
                let (map, size) = message::encode(&p.map);
                bytes += size;
                decoded.push(Part { map, ..p });
            }
            bytes += message::extra_bytes(r.trajectory().len(), r.sightings().len(), decoded.len());
            for to in receivers {
                let link = self.link_state(i, to, channel);
                let (from_name, to_name) = (self.names[i].clone(), self.receiver_name(to));
                if !link.up {
                    self.events.push(Event::Failure {
                        time,
                        from: from_name,
                        to: to_name,
                        reason: format!(
                            "no link (quality {:.2} below {:.2}: {:.1} m, {} walls)",
                            link.quality, self.spec.link.threshold, link.distance_m, link.walls
                        ),
                        quality: link.quality,
                    });
                    continue;
                }
                self.sequence[i] += 1;
                let arrives_at = time + self.link.transfer_seconds(bytes);
                self.events.push(Event::Send {
                    time,
                    from: from_name,
                    to: to_name,
                    sequence: self.sequence[i],
                    bytes,
                    distance_m: link.distance_m,
                    walls: link.walls,
                    quality: link.quality,
                    arrives_at,
                });
                self.in_flight.push(MapMessage {
                    from: i,
                    to,
                    sequence: self.sequence[i],
                    sent_at: time,
                    arrives_at,
                    parts: decoded.clone(),
                    trajectory: r.trajectory().to_vec(),
                    sightings: r.sightings().to_vec(),
                    bytes,
                });
            }
        }
    }

    /// The sources a merger aligns: its own map first (a robot's), then each received message's
    /// parts fused, by sender.
    fn sources(&self, by: MergerId) -> Option<(Vec<MapSource<'_>>, Vec<&Received>)> {
        let mut sources = Vec::new();
        let inbox = match by {
            MergerId::Robot(i) => {
                let (_, map) = self.peers[i].own.as_ref()?;
                sources.push(MapSource { owner: i, map });
                &self.peers[i].inbox
            }
            // The global map is in the first robot's frame: nothing before its map came.
            MergerId::Server => {
                self.server.inbox.get(&0)?;
                &self.server.inbox
            }
        };
        let received: Vec<&Received> = inbox.values().collect();
        sources.extend(received.iter().map(|r| MapSource {
            owner: r.message.from,
            map: &r.fused,
        }));
        Some((sources, received))
    }

    fn merger(&self, by: MergerId) -> &MapMerger {
        match by {
            MergerId::Robot(i) => &self.peers[i].merger,
            MergerId::Server => &self.server.merger,
        }
    }

    fn merger_mut(&mut self, by: MergerId) -> &mut MapMerger {
        match by {
            MergerId::Robot(i) => &mut self.peers[i].merger,
            MergerId::Server => &mut self.server.merger,
        }
    }

    /// A merger's merged map at `resolution` (its first source's own by default), from the
    /// transforms already valid (no alignment).
    fn view_of(
        &self,
        by: MergerId,
        robots: &[RobotAgent],
        resolution: Option<f64>,
    ) -> Option<MergedView> {
        let (sources, received) = self.sources(by)?;
        let poses = self.merger(by).join_valid(&sources);
        let resolution = resolution.unwrap_or(self.resolutions[sources[0].owner]);
        compose(
            by,
            robots,
            &sources,
            &received,
            poses,
            resolution,
            self.spec.fusion,
        )
    }

    /// Robot `i`'s merged map now at its own resolution: its own map and the partial maps of
    /// every teammate whose transform is valid.
    pub fn merged_view(&self, i: usize, robots: &[RobotAgent]) -> Option<MergedView> {
        self.view_of(MergerId::Robot(i), robots, None)
    }

    /// Robot `i`'s merged map at `resolution`.
    pub fn merged_view_at(
        &self,
        i: usize,
        robots: &[RobotAgent],
        resolution: f64,
    ) -> Option<MergedView> {
        self.view_of(MergerId::Robot(i), robots, Some(resolution))
    }

    /// The server's global map at `resolution` from the latest maps it received (frame of the
    /// first robot).
    pub fn server_view_at(&self, robots: &[RobotAgent], resolution: f64) -> Option<MergedView> {
        self.view_of(MergerId::Server, robots, Some(resolution))
    }

    /// The merges of `by` at `time`, their alignments run together in parallel (a tick's
    /// mergers are independent: each aligns its own copies of the maps).
    fn merge_at(&mut self, time: f64, by: &[MergerId], robots: &[RobotAgent]) -> Vec<Published> {
        for &m in by {
            match m {
                MergerId::Robot(i) => self.peers[i].dirty = false,
                MergerId::Server => self.server.dirty = false,
            }
        }
        let n = self.names.len();
        let merged: Vec<_> = {
            let mut ready = Vec::new();
            for &m in by {
                let Some((sources, received)) = self.sources(m) else {
                    continue;
                };
                let mut sightings: Vec<&[Sighting]> = vec![&[]; n];
                let mut trajectories: Vec<Option<&[TrajectoryPoint]>> = vec![None; n];
                if let MergerId::Robot(i) = m {
                    sightings[i] = robots[i].sightings();
                    trajectories[i] = Some(robots[i].trajectory());
                }
                for r in &received {
                    sightings[r.message.from] = &r.message.sightings;
                    trajectories[r.message.from] = Some(&r.message.trajectory);
                }
                let hint = |a: usize, b: usize| -> Option<Pose2> {
                    hints::rendezvous_hint(a, b, &sightings, &trajectories)
                };
                let plan = self.merger(m).plan(&sources, &hint);
                ready.push((m, sources, received, plan));
            }
            let jobs: Vec<(usize, usize)> = ready
                .iter()
                .enumerate()
                .flat_map(|(k, (_, _, _, plan))| (0..plan.jobs.len()).map(move |j| (k, j)))
                .collect();
            let prepared = crate::merge::align::PreparedMaps::default();
            let done = crate::parallel::map_costliest_first(
                &jobs,
                |&(k, j)| ready[k].3.jobs[j].cost_class(),
                |&(k, j)| ready[k].3.jobs[j].run(&prepared),
            );
            let mut done = done.into_iter();
            let mut applied = Vec::with_capacity(ready.len());
            for (m, sources, received, plan) in ready {
                let mine: Vec<_> = done.by_ref().take(plan.jobs.len()).collect();
                // A copy learns while the sources borrow the inbox; it replaces the original below.
                let mut merger = self.merger(m).clone();
                let round = merger.apply(&sources, plan, mine);
                applied.push((m, sources, received, round, merger));
            }
            // The mergers' fusions are independent too.
            let views = crate::parallel::map(&applied, |(m, sources, received, round, _)| {
                compose(
                    *m,
                    robots,
                    sources,
                    received,
                    round.poses.clone(),
                    self.resolutions[sources[0].owner],
                    self.spec.fusion,
                )
            });
            applied
                .into_iter()
                .zip(views)
                .map(|((m, sources, _, round, merger), view)| {
                    let copies: Vec<OccupancyGrid> =
                        sources.iter().map(|s| s.map.clone()).collect();
                    (m, round, view, copies, merger)
                })
                .collect::<Vec<_>>()
        };
        let mut published = Vec::new();
        for (m, round, view, copies, merger) in merged {
            *self.merger_mut(m) = merger;
            if let Some(view) = view {
                published.push(self.publish(time, m, copies, view, round));
            }
        }
        published
    }

    fn publish(
        &mut self,
        time: f64,
        by: MergerId,
        sources: Vec<OccupancyGrid>,
        view: MergedView,
        round: MergeRound,
    ) -> Published {
        let by_name = self.merger_name(by);
        for p in round.pairs.iter().filter(|p| p.realigned) {
            let best = p.alignment.hypotheses.first();
            self.events.push(Event::Merge {
                time,
                by: by_name.clone(),
                a: self.names[p.a].clone(),
                b: self.names[p.b].clone(),
                status: p.alignment.status,
                state: p.state,
                hinted: p.hinted,
                found: p.alignment.transform().as_ref().map(Into::into),
                acceptance: best.map(|h| h.acceptance),
                reason: p.alignment.reason.clone(),
                rotation_error_deg: None,
                translation_error_m: None,
            });
        }
        self.events.push(Event::Publish {
            time,
            by: by_name,
            maps: view
                .contributors
                .iter()
                .map(|&o| self.names[o].clone())
                .collect(),
            occupied_f1: None,
            coverage: None,
        });
        Published {
            by,
            time,
            sources,
            view,
            round,
        }
    }

    /// `robot_0` or `server`.
    pub fn merger_name(&self, by: MergerId) -> String {
        match by {
            MergerId::Robot(i) => self.names[i].clone(),
            MergerId::Server => SERVER.into(),
        }
    }

    /// Every pair's standing at `by`.
    pub fn pair_states(&self, by: MergerId) -> Vec<merger::PairStatus<'_>> {
        match by {
            MergerId::Robot(i) => self.peers[i].merger.states(),
            MergerId::Server => self.server.merger.states(),
        }
    }
}

/// The partial maps the joined sources stand for, placed in the first source's frame and fused
/// at `resolution`. A robot's own map is its own newest part; of several copies of a teammate's
/// map (through different senders) the newest is kept.
fn compose(
    by: MergerId,
    robots: &[RobotAgent],
    sources: &[MapSource],
    received: &[&Received],
    poses: Vec<Option<Pose2>>,
    resolution: f64,
    rule: FusionRule,
) -> Option<MergedView> {
    let mut chosen: BTreeMap<usize, (u64, Pose2, &OccupancyGrid)> = BTreeMap::new();
    let own = match by {
        MergerId::Robot(i) => Some(i),
        MergerId::Server => None,
    };
    if let Some(i) = own {
        chosen.insert(i, (u64::MAX, Pose2::identity(), sources[0].map));
    }
    let first_received = usize::from(own.is_some());
    for (k, r) in received.iter().enumerate() {
        let Some(at) = poses[first_received + k] else {
            continue;
        };
        for p in &r.message.parts {
            let newer = chosen
                .get(&p.owner)
                .is_none_or(|(version, _, _)| *version < p.version);
            if newer {
                chosen.insert(p.owner, (p.version, at * p.pose, &p.map));
            }
        }
    }
    let placed: Vec<PlacedGrid> = chosen
        .values()
        .map(|(_, pose, map)| PlacedGrid {
            grid: map,
            pose: *pose,
        })
        .collect();
    let fused = fuse(&placed, resolution, rule)?;
    let parts = chosen
        .iter()
        .map(|(&owner, (version, pose, map))| Part {
            owner,
            version: if Some(owner) == own {
                robots[owner].scans()
            } else {
                *version
            },
            pose: *pose,
            map: (*map).clone(),
        })
        .collect();
    Some(MergedView {
        owners: sources.iter().map(|s| s.owner).collect(),
        poses,
        contributors: chosen.keys().copied().collect(),
        parts,
        fused,
    })
}
