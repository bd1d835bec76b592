//! The `[exchange]` table (how robots share maps, over which links) and a robot's `fiducial`
//! table (its teammate detector).

use super::checker::Checker;
use crate::error::Result;
use crate::grid::FusionRule;
use serde::Deserialize;

/// How partial maps travel.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum ExchangePolicy {
    /// No exchange while running; the final maps are merged once at the end.
    None,
    /// A server receives every robot's partial map at `rate_hz`, merges them and publishes the
    /// global map (the seed's arena #1 experiment: 0.2 Hz).
    Centralized {
        /// Rounds per second.
        rate_hz: f64,
    },
    /// Every `period_s` each robot sends its map to its teammates, and merges what it receives
    /// with its own (the seed's classroom experiments: 30 s).
    Peer {
        /// Seconds between sends.
        period_s: f64,
    },
}

impl ExchangePolicy {
    /// Seconds between rounds (infinite without exchange).
    pub fn period_s(&self) -> f64 {
        match self {
            ExchangePolicy::None => f64::INFINITY,
            ExchangePolicy::Centralized { rate_hz } => 1.0 / rate_hz,
            ExchangePolicy::Peer { period_s } => *period_s,
        }
    }

    /// `none`, `centralized` or `peer`.
    pub fn name(&self) -> &'static str {
        match self {
            ExchangePolicy::None => "none",
            ExchangePolicy::Centralized { .. } => "centralized",
            ExchangePolicy::Peer { .. } => "peer",
        }
    }
}

/// The radio: quality `(1 − d / range_m) · (1 − wall_loss)^walls` for a link of length `d` that
/// crosses `walls` walls of the raster; nothing passes below `threshold`.
#[derive(Debug, Clone, Copy, PartialEq, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct LinkSpec {
    /// Distance at which the quality reaches zero (m). Default 40.
    pub range_m: f64,
    /// Share of the quality each crossed wall takes away, in [0, 1). Default 0.2.
    pub wall_loss: f64,
    /// Least quality that carries a message, in [0, 1]. Default 0.3.
    pub threshold: f64,
    /// Throughput of a link (kbit/s): a map of `b` compressed bytes takes 8b / (1000 · this) s.
    /// Default 2000.
    pub bandwidth_kbps: f64,
    /// Where the centralized server's antenna stands (world frame, m); absent, every robot
    /// reaches the server (a wired infrastructure).
    pub server: Option<[f64; 2]>,
}

impl Default for LinkSpec {
    fn default() -> Self {
        Self {
            range_m: 40.0,
            wall_loss: 0.2,
            threshold: 0.3,
            bandwidth_kbps: 2000.0,
            server: None,
        }
    }
}

/// Temporal validation: a pair's new transform is used once it agrees with the previous
/// estimate within these tolerances.
#[derive(Debug, Clone, Copy, PartialEq, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct ValidationSpec {
    /// Δθ (degrees). Default 2.
    pub max_rotation_deg: f64,
    /// Δx and Δy (m). Default 0.1.
    pub max_translation_m: f64,
}

impl Default for ValidationSpec {
    fn default() -> Self {
        Self {
            max_rotation_deg: 2.0,
            max_translation_m: 0.1,
        }
    }
}

/// The validated `[exchange]` table.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ExchangeSpec {
    /// The policy.
    pub policy: ExchangePolicy,
    /// How merged maps (and the global map) combine overlapping cells: `logodds` (default) or
    /// `max`. On classroom-three's final maps at 0.01 m, log-odds fusion scored occupied F1
    /// 0.96 against 0.91 for the max rule: where two maps disagree by a cell, the max rule keeps
    /// both walls, log-odds keeps neither.
    pub fusion: FusionRule,
    /// The links.
    pub link: LinkSpec,
    /// Temporal validation.
    pub validation: ValidationSpec,
}

impl Default for ExchangeSpec {
    fn default() -> Self {
        Self {
            policy: ExchangePolicy::None,
            fusion: FusionRule::LogOdds,
            link: LinkSpec::default(),
            validation: ValidationSpec::default(),
        }
    }
}

/// `[exchange]` as written.
#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub(super) struct ExchangeFile {
    policy: String,
    fusion: Option<String>,
    rate_hz: Option<f64>,
    period_s: Option<f64>,
    #[serde(default)]
    link: LinkSpec,
    #[serde(default)]
    validation: ValidationSpec,
}

/// Largest exchange rate: one round per 10 ms step is already more than a radio carries.
const MAX_RATE_HZ: f64 = 100.0;

impl ExchangeFile {
    pub(super) fn check(self, c: &Checker) -> Result<ExchangeSpec> {
        let policy = match self.policy.as_str() {
            "none" => ExchangePolicy::None,
            "centralized" => {
                let rate = c.positive("exchange.rate_hz", self.rate_hz.unwrap_or(0.2))?;
                if rate > MAX_RATE_HZ {
                    return Err(c.fail(
                        "exchange.rate_hz",
                        format!("must be at most {MAX_RATE_HZ} Hz, found {rate}"),
                    ));
                }
                ExchangePolicy::Centralized { rate_hz: rate }
            }
            "peer" => {
                let period = c.positive("exchange.period_s", self.period_s.unwrap_or(30.0))?;
                if period < 1.0 / MAX_RATE_HZ {
                    return Err(c.fail(
                        "exchange.period_s",
                        format!("must be at least {} s, found {period}", 1.0 / MAX_RATE_HZ),
                    ));
                }
                ExchangePolicy::Peer { period_s: period }
            }
            other => {
                return Err(c.fail(
                    "exchange.policy",
                    format!("unknown policy `{other}` (expected none, centralized or peer)"),
                ));
            }
        };
        let misplaced = match policy {
            ExchangePolicy::Centralized { .. } => self.period_s.map(|_| "period_s"),
            ExchangePolicy::Peer { .. } => self.rate_hz.map(|_| "rate_hz"),
            ExchangePolicy::None => None,
        };
        if let Some(key) = misplaced {
            return Err(c.fail(
                &format!("exchange.{key}"),
                format!("does not apply to the `{}` policy", policy.name()),
            ));
        }
        let fusion = match self.fusion.as_deref() {
            None | Some("logodds") => FusionRule::LogOdds,
            Some("max") => FusionRule::Max,
            Some(other) => {
                return Err(c.fail(
                    "exchange.fusion",
                    format!("unknown fusion rule `{other}` (expected logodds or max)"),
                ));
            }
        };
        let l = self.link;
        c.positive("exchange.link.range_m", l.range_m)?;
        c.finite("exchange.link.wall_loss", l.wall_loss)?;
        if !(0.0..1.0).contains(&l.wall_loss) {
            return Err(c.fail(
                "exchange.link.wall_loss",
                format!("must be in [0, 1), found {}", l.wall_loss),
            ));
        }
        c.finite("exchange.link.threshold", l.threshold)?;
        if !(0.0..=1.0).contains(&l.threshold) {
            return Err(c.fail(
                "exchange.link.threshold",
                format!("must be in [0, 1], found {}", l.threshold),
            ));
        }
        c.positive("exchange.link.bandwidth_kbps", l.bandwidth_kbps)?;
        if let Some([x, y]) = l.server {
            c.finite("exchange.link.server[0]", x)?;
            c.finite("exchange.link.server[1]", y)?;
        }
        let v = self.validation;
        c.positive("exchange.validation.max_rotation_deg", v.max_rotation_deg)?;
        c.positive("exchange.validation.max_translation_m", v.max_translation_m)?;
        Ok(ExchangeSpec {
            policy,
            fusion,
            link: l,
            validation: v,
        })
    }
}

/// A teammate detector like Stage's fiducial sensor: each teammate within range, inside the field
/// of view and in line of sight is reported with a noisy range, bearing and heading, and its
/// size. Having one turns mutual detection on: beams that hit a detected teammate are left out of
/// the map, and each sighting suggests the transform between two robots' maps. Angles are radians
/// here; the file gives them in degrees.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct FiducialSpec {
    /// Largest detection range (m). Default 5.
    pub range: f64,
    /// Field of view (rad), centred on the heading. Default 2π (`fov_deg = 360`).
    pub fov: f64,
    /// σ of the range noise (m). Default 0.02.
    pub range_sigma: f64,
    /// σ of the bearing noise (rad). Default 1° (`bearing_sigma_deg = 1`).
    pub bearing_sigma: f64,
    /// σ of the heading noise (rad). Default 2° (`heading_sigma_deg = 2`).
    pub heading_sigma: f64,
}

impl Default for FiducialSpec {
    fn default() -> Self {
        FiducialFile::default().as_spec()
    }
}

/// A robot's `fiducial` table as written (degrees).
#[derive(Debug, Clone, Copy, PartialEq, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub(super) struct FiducialFile {
    range: f64,
    fov_deg: f64,
    range_sigma: f64,
    bearing_sigma_deg: f64,
    heading_sigma_deg: f64,
}

impl Default for FiducialFile {
    fn default() -> Self {
        Self {
            range: 5.0,
            fov_deg: 360.0,
            range_sigma: 0.02,
            bearing_sigma_deg: 1.0,
            heading_sigma_deg: 2.0,
        }
    }
}

impl FiducialFile {
    fn as_spec(&self) -> FiducialSpec {
        FiducialSpec {
            range: self.range,
            fov: self.fov_deg.to_radians(),
            range_sigma: self.range_sigma,
            bearing_sigma: self.bearing_sigma_deg.to_radians(),
            heading_sigma: self.heading_sigma_deg.to_radians(),
        }
    }

    /// Checks the values as written and converts the angles to radians.
    pub(super) fn check(self, c: &Checker, field: &str) -> Result<FiducialSpec> {
        let f = |k: &str| format!("{field}.{k}");
        c.positive(&f("range"), self.range)?;
        c.positive(&f("fov_deg"), self.fov_deg)?;
        if self.fov_deg > 360.0 {
            return Err(c.fail(
                &f("fov_deg"),
                format!("must be at most 360, found {}", self.fov_deg),
            ));
        }
        c.non_negative(&f("range_sigma"), self.range_sigma)?;
        c.non_negative(&f("bearing_sigma_deg"), self.bearing_sigma_deg)?;
        c.non_negative(&f("heading_sigma_deg"), self.heading_sigma_deg)?;
        Ok(self.as_spec())
    }
}
