//! The exchange's events, one JSON object per line of `events.jsonl`: every send, receive,
//! failure, merge and publication, in time order.

use crate::merge::AlignStatus;
use crate::merge::temporal::PairState;
use crate::pose::JsonPose;
use serde::Serialize;

/// Who merged: a robot (by name) or the server.
pub type Merger = String;

/// One event.
#[derive(Debug, Clone, Serialize, PartialEq)]
#[serde(tag = "event", rename_all = "snake_case")]
pub enum Event {
    /// A teammate seen for the first time by a robot's detector.
    FirstSighting {
        /// Time (s).
        time: f64,
        /// The robot that saw.
        robot: String,
        /// The robot seen.
        teammate: String,
        /// Measured range (m).
        range_m: f64,
    },
    /// A map left its sender.
    Send {
        /// Time (s).
        time: f64,
        /// Sender.
        from: String,
        /// Receiver (a robot, or `server`).
        to: String,
        /// Message number of the sender.
        sequence: u64,
        /// Compressed size (bytes).
        bytes: usize,
        /// Link length (m).
        distance_m: f64,
        /// Walls crossed.
        walls: usize,
        /// Link quality in [0, 1].
        quality: f64,
        /// Expected arrival (s).
        arrives_at: f64,
    },
    /// A map arrived.
    Receive {
        /// Time (s).
        time: f64,
        /// Sender.
        from: String,
        /// Receiver.
        to: String,
        /// Message number of the sender.
        sequence: u64,
        /// Compressed size (bytes).
        bytes: usize,
    },
    /// A map could not be sent, or was lost on the way.
    Failure {
        /// Time (s).
        time: f64,
        /// Sender.
        from: String,
        /// Receiver.
        to: String,
        /// Why.
        reason: String,
        /// Link quality in [0, 1] at that moment.
        quality: f64,
    },
    /// One pair aligned during a merge.
    Merge {
        /// Time (s).
        time: f64,
        /// Who merged.
        by: Merger,
        /// First map's owner.
        a: String,
        /// Second map's owner.
        b: String,
        /// The engine's verdict this time.
        status: AlignStatus,
        /// The pair's validation state after it.
        state: PairState,
        /// Whether a rendezvous hint seeded the search.
        hinted: bool,
        /// This round's estimate (pose of b's map frame in a's), if aligned.
        found: Option<JsonPose>,
        /// Its acceptance index.
        acceptance: Option<f64>,
        /// The engine's reason.
        reason: String,
        /// Rotation error of this estimate against the truth (degrees), if aligned.
        rotation_error_deg: Option<f64>,
        /// Translation error of this estimate (m), if aligned.
        translation_error_m: Option<f64>,
    },
    /// A merged map made public (the server's global map, or a robot's merged map).
    Publish {
        /// Time (s).
        time: f64,
        /// Who merged.
        by: Merger,
        /// Owners of the maps in it.
        maps: Vec<String>,
        /// Its occupied F1 (one-cell tolerance) against the truth.
        occupied_f1: Option<f64>,
        /// Its coverage of the truth's free space.
        coverage: Option<f64>,
    },
}

impl Event {
    /// One line for a person watching: what happened, who, when.
    pub fn summary(&self) -> String {
        match self {
            Event::FirstSighting {
                time,
                robot,
                teammate,
                range_m,
            } => format!("{time:7.1} s  {robot} sees {teammate} at {range_m:.1} m"),
            Event::Send {
                time,
                from,
                to,
                bytes,
                quality,
                ..
            } => format!(
                "{time:7.1} s  {from} sent {:.0} kB to {to} (link {quality:.2})",
                *bytes as f64 / 1e3
            ),
            Event::Receive { time, from, to, .. } => {
                format!("{time:7.1} s  {to} received {from}'s maps")
            }
            Event::Failure {
                time,
                from,
                to,
                reason,
                ..
            } => format!("{time:7.1} s  {from} could not send to {to}: {reason}"),
            Event::Merge {
                time,
                by,
                a,
                b,
                status,
                state,
                acceptance,
                ..
            } => format!(
                "{time:7.1} s  {by} merged {a} + {b}: {status:?}, {state:?}{}",
                acceptance.map_or(String::new(), |x| format!(", acceptance {x:.3}"))
            ),
            Event::Publish { time, by, maps, .. } => {
                format!("{time:7.1} s  {by} published a map of {}", maps.join(", "))
            }
        }
    }

    /// When it happened (s).
    pub fn time(&self) -> f64 {
        match self {
            Event::FirstSighting { time, .. }
            | Event::Send { time, .. }
            | Event::Receive { time, .. }
            | Event::Failure { time, .. }
            | Event::Merge { time, .. }
            | Event::Publish { time, .. } => *time,
        }
    }
}

/// The events as JSON lines.
pub fn to_json_lines(events: &[Event]) -> String {
    let mut out = String::new();
    for e in events {
        out.push_str(&serde_json::to_string(e).expect("events serialise"));
        out.push('\n');
    }
    out
}

/// The centralized server's name in events and reports.
pub const SERVER_NAME: &str = "server";
