//! Temporal validation (the seed's rule): when the same pair of maps is aligned again over time,
//! a new transform becomes valid only when it agrees with the previous estimate for that pair
//! within Δθ, Δx, Δy. A single estimate, however good its scores, is only pending.

use crate::pose::{Pose2, angle_distance, xy_theta};
use serde::Serialize;

/// The agreement asked of two consecutive estimates.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct TemporalOptions {
    /// Largest rotation difference (rad). Default 2°.
    pub max_dtheta: f64,
    /// Largest x difference (m). Default 0.1.
    pub max_dx: f64,
    /// Largest y difference (m). Default 0.1.
    pub max_dy: f64,
}

impl Default for TemporalOptions {
    fn default() -> Self {
        Self {
            max_dtheta: 2f64.to_radians(),
            max_dx: 0.1,
            max_dy: 0.1,
        }
    }
}

/// A pair's state.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
#[serde(rename_all = "snake_case")]
pub enum PairState {
    /// No transform confirmed yet.
    Pending,
    /// Two consecutive estimates agreed; the transform may be used.
    Valid,
}

/// The validation of one pair of maps over time.
#[derive(Debug, Clone, PartialEq)]
pub struct PairValidator {
    options: TemporalOptions,
    last: Option<Pose2>,
    valid: Option<Pose2>,
}

impl PairValidator {
    /// A pair with no estimate yet.
    pub fn new(options: TemporalOptions) -> Self {
        Self {
            options,
            last: None,
            valid: None,
        }
    }

    /// Takes the newest alignment result (`None`: the pair could not be aligned this time) and
    /// returns the state. A valid transform stays valid until a confirmed new one replaces it.
    pub fn update(&mut self, estimate: Option<Pose2>) -> PairState {
        if let Some(new) = estimate {
            if let Some(last) = self.last
                && self.agree(&last, &new)
            {
                self.valid = Some(new);
            }
            self.last = Some(new);
        }
        self.state()
    }

    fn agree(&self, a: &Pose2, b: &Pose2) -> bool {
        let (ax, ay, at) = xy_theta(a);
        let (bx, by, bt) = xy_theta(b);
        (ax - bx).abs() <= self.options.max_dx
            && (ay - by).abs() <= self.options.max_dy
            && angle_distance(at, bt) <= self.options.max_dtheta
    }

    /// Pending or valid.
    pub fn state(&self) -> PairState {
        if self.valid.is_some() {
            PairState::Valid
        } else {
            PairState::Pending
        }
    }

    /// The transform to use, once valid.
    pub fn transform(&self) -> Option<Pose2> {
        self.valid
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::pose::pose;

    #[test]
    fn a_transform_is_held_until_confirmed() {
        let mut v = PairValidator::new(TemporalOptions::default());
        assert_eq!(v.update(Some(pose(1.0, 2.0, 0.5))), PairState::Pending);
        assert_eq!(v.transform(), None);
        // A disagreeing estimate (0.3 m off in x) is not a confirmation.
        assert_eq!(v.update(Some(pose(1.3, 2.0, 0.5))), PairState::Pending);
        // A failed alignment changes nothing.
        assert_eq!(v.update(None), PairState::Pending);
        // Agreeing with the last one (within 0.1 m and 2°) confirms it.
        assert_eq!(v.update(Some(pose(1.35, 2.05, 0.51))), PairState::Valid);
        assert_eq!(v.transform(), Some(pose(1.35, 2.05, 0.51)));
        // A valid pair keeps its transform through an outlier, and takes a confirmed new one.
        assert_eq!(v.update(Some(pose(5.0, 0.0, 2.0))), PairState::Valid);
        assert_eq!(v.transform(), Some(pose(1.35, 2.05, 0.51)));
        v.update(Some(pose(5.02, 0.01, 2.0)));
        assert_eq!(v.transform(), Some(pose(5.02, 0.01, 2.0)));
    }

    #[test]
    fn each_tolerance_is_checked() {
        let options = TemporalOptions::default();
        for (dx, dy, dt, agrees) in [
            (0.09, 0.0, 0.0, true),
            (0.11, 0.0, 0.0, false),
            (0.0, 0.11, 0.0, false),
            (0.0, 0.0, 3f64.to_radians(), false),
            (0.0, 0.0, 1.9f64.to_radians(), true),
        ] {
            let mut v = PairValidator::new(options);
            v.update(Some(pose(0.0, 0.0, 3.1)));
            let state = v.update(Some(pose(dx, dy, 3.1 + dt)));
            assert_eq!(state == PairState::Valid, agrees, "{dx} {dy} {dt}");
        }
    }
}
