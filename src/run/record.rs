//! The run's observer of the exchange: it holds the truth, which no robot may see, and scores
//! every merged map made public, checks every transform found against the true one, and draws
//! the partial and merged maps whenever a merger's map first takes in another robot's.

use super::report::{MergeOverTime, TimelinePoint};
use crate::error::Result;
use crate::exchange::{Event, MergerId, Published};
use crate::grid::OccupancyGrid;
use crate::pictures::{Picture, ROBOT_COLOURS, known_part, save_png};
use crate::pose::Pose2;
use crate::score::{score_map, transform_error};
use std::collections::{BTreeMap, BTreeSet};
use std::path::PathBuf;
use std::time::Instant;

/// See the module doc.
pub struct Recorder<'a> {
    names: &'a [String],
    starts: &'a [Pose2],
    truth: &'a OccupancyGrid,
    pictures: PathBuf,
    joined: BTreeMap<MergerId, BTreeSet<usize>>,
    /// Every publication, scored.
    pub timeline: Vec<TimelinePoint>,
    /// Every pair alignment, checked.
    pub merges: Vec<MergeOverTime>,
    /// Wall-clock seconds spent here.
    pub seconds: f64,
}

impl<'a> Recorder<'a> {
    /// A recorder for robots `names` that started at `starts` (world frame), drawing into
    /// `pictures`.
    pub fn new(
        names: &'a [String],
        starts: &'a [Pose2],
        truth: &'a OccupancyGrid,
        pictures: PathBuf,
    ) -> Self {
        Self {
            names,
            starts,
            truth,
            pictures,
            joined: BTreeMap::new(),
            timeline: Vec::new(),
            merges: Vec::new(),
            seconds: 0.0,
        }
    }

    /// The true pose of b's map frame in a's.
    pub fn true_transform(&self, a: usize, b: usize) -> Pose2 {
        self.starts[a].inverse() * self.starts[b]
    }

    /// Scores and checks one publication named `by`.
    pub fn record(&mut self, by: &str, p: &Published) -> Result<()> {
        let started = Instant::now();
        let frame = p.view.owners[0];
        let score = score_map(&p.view.fused, &self.starts[frame], self.truth);
        let joined = &p.view.contributors;
        self.timeline.push(TimelinePoint {
            time: p.time,
            by: by.to_string(),
            maps: joined.iter().map(|&o| self.names[o].clone()).collect(),
            occupied_f1: score.occupied_tol1.f1,
            coverage: score.coverage,
        });
        for pair in p.round.pairs.iter().filter(|q| q.realigned) {
            let truth = self.true_transform(pair.a, pair.b);
            let found = pair
                .alignment
                .transform()
                .map(|t| transform_error(&t, &truth));
            let valid = pair.transform.map(|t| transform_error(&t, &truth));
            self.merges.push(MergeOverTime {
                time: p.time,
                by: by.to_string(),
                a: self.names[pair.a].clone(),
                b: self.names[pair.b].clone(),
                status: pair.alignment.status,
                state: pair.state,
                hinted: pair.hinted,
                acceptance: pair.alignment.hypotheses.first().map(|h| h.acceptance),
                rotation_error_deg: found.map(|e| e.0),
                translation_error_m: found.map(|e| e.1),
                valid_rotation_error_deg: valid.map(|e| e.0),
                valid_translation_error_m: valid.map(|e| e.1),
                occupied_f1: score.occupied_tol1.f1,
                coverage: score.coverage,
                millis: pair.millis,
            });
        }
        let before = self.joined.entry(p.by).or_default();
        let grew = joined.len() >= 2 && joined.iter().any(|o| !before.contains(o));
        before.extend(joined.iter().copied());
        if grew {
            self.draw_join(by, p)?;
        }
        self.seconds += started.elapsed().as_secs_f64();
        Ok(())
    }

    /// The seed's figures of a meeting: each partial map as the merger held it, and the merge.
    fn draw_join(&self, by: &str, p: &Published) -> Result<()> {
        let stem = format!("{by}_merge_{:.0}s", p.time);
        let v = &p.view;
        let mut merged = Picture::new(known_part(&v.fused, 20));
        merged.map(&v.fused, &Pose2::identity());
        for ((owner, map), pose) in v.owners.iter().zip(&p.sources).zip(&v.poses) {
            if pose.is_none() {
                continue;
            }
            let mut partial = Picture::new(known_part(map, 10));
            partial.map(map, &Pose2::identity());
            save_png(
                &partial.finish(&format!(
                    "map of {} as {by} held it at {:.0} s, frame of {}",
                    self.names[*owner], p.time, self.names[*owner]
                )),
                &self
                    .pictures
                    .join(format!("{stem}_{}.png", self.names[*owner])),
            )?;
        }
        // Each partial map's frame origin (its robot's start) marked in the merge.
        for part in &v.parts {
            let colour = ROBOT_COLOURS[part.owner % ROBOT_COLOURS.len()];
            merged.trajectory(&[part.pose], colour, &self.names[part.owner]);
        }
        save_png(
            &merged.finish(&format!(
                "{by} merged map at {:.0} s, frame of {}",
                p.time, self.names[v.owners[0]]
            )),
            &self.pictures.join(format!("{stem}.png")),
        )
    }

    /// Completes the exchange's events with what only the truth knows: each merge's transform
    /// error and each publication's scores.
    pub fn complete(&self, events: &mut [Event]) {
        let mut merges = self.merges.iter();
        let mut timeline = self.timeline.iter();
        for e in events.iter_mut() {
            match e {
                Event::Merge {
                    rotation_error_deg,
                    translation_error_m,
                    ..
                } => {
                    if let Some(m) = merges.next() {
                        *rotation_error_deg = m.rotation_error_deg;
                        *translation_error_m = m.translation_error_m;
                    }
                }
                Event::Publish {
                    occupied_f1,
                    coverage,
                    ..
                } => {
                    if let Some(t) = timeline.next() {
                        *occupied_f1 = Some(t.occupied_f1);
                        *coverage = Some(t.coverage);
                    }
                }
                _ => {}
            }
        }
    }
}
