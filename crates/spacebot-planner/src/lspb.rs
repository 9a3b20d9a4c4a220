//! Trapezoidal velocity profiles with parabolic blends (LSPB), straight-line trajectories and obstacle motions.

use serde::{Deserialize, Serialize};
use spacebot_dyn::math::{Real, Vec2};

use crate::error::{Error, Result};
use crate::kind::{Coords, Point};

/// A normalised LSPB profile `s(t)` from 0 to 1 over `duration` seconds: constant acceleration for the
/// blend time, constant velocity, constant deceleration for the blend time. At rest at both ends.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct LspbProfile {
    duration: Real,
    blend: Real,
    cruise_speed: Real,
}

impl LspbProfile {
    /// A profile of `duration` s with blends of `blend` s at each end.
    ///
    /// # Errors
    /// [`Error::InvalidProfile`] unless `duration > 0` and `0 < blend <= duration / 2`, all finite.
    pub fn new(duration: Real, blend: Real) -> Result<Self> {
        if !(duration.is_finite() && duration > 0.0) {
            return Err(Error::InvalidProfile { field: "duration", value: duration, reason: "must be finite and > 0" });
        }
        if !(blend.is_finite() && blend > 0.0 && blend <= duration / 2.0) {
            return Err(Error::InvalidProfile { field: "blend", value: blend, reason: "must be in (0, duration / 2]" });
        }
        Ok(Self { duration, blend, cruise_speed: 1.0 / (duration - blend) })
    }

    /// A profile whose blend time is `fraction * duration`.
    ///
    /// # Errors
    /// As [`LspbProfile::new`]: the fraction must be in (0, 0.5].
    pub fn with_blend_fraction(duration: Real, fraction: Real) -> Result<Self> {
        Self::new(duration, fraction * duration)
    }

    /// Duration, s.
    pub fn duration(&self) -> Real {
        self.duration
    }

    /// Blend time, s.
    pub fn blend(&self) -> Real {
        self.blend
    }

    /// `s(t)`, clamped to 0 before the start and 1 after the end.
    pub fn position(&self, t: Real) -> Real {
        let (tf, tb, v) = (self.duration, self.blend, self.cruise_speed);
        if t <= 0.0 {
            0.0
        } else if t < tb {
            0.5 * v / tb * t * t
        } else if t <= tf - tb {
            v * (t - 0.5 * tb)
        } else if t < tf {
            let r = tf - t;
            1.0 - 0.5 * v / tb * r * r
        } else {
            1.0
        }
    }

    /// `s_dot(t)`, 1/s.
    pub fn velocity(&self, t: Real) -> Real {
        let (tf, tb, v) = (self.duration, self.blend, self.cruise_speed);
        if t <= 0.0 || t >= tf {
            0.0
        } else if t < tb {
            v / tb * t
        } else if t <= tf - tb {
            v
        } else {
            v / tb * (tf - t)
        }
    }

    /// `s_ddot(t)`, 1/s^2.
    pub fn acceleration(&self, t: Real) -> Real {
        let (tf, tb, v) = (self.duration, self.blend, self.cruise_speed);
        if t <= 0.0 || t >= tf {
            0.0
        } else if t < tb {
            v / tb
        } else if t <= tf - tb {
            0.0
        } else {
            -v / tb
        }
    }
}

/// A straight line from `start` to `end` (m) timed by an LSPB profile.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct LineTrajectory<P: Point = Vec2> {
    /// Start point, m.
    pub start: P,
    /// End point, m.
    pub end: P,
    /// Timing.
    pub profile: LspbProfile,
}

impl<P: Point> LineTrajectory<P> {
    /// Position at time `t`, m.
    pub fn position(&self, t: Real) -> P {
        self.start + (self.end - self.start) * self.profile.position(t)
    }

    /// Velocity at time `t`, m/s.
    pub fn velocity(&self, t: Real) -> P {
        (self.end - self.start) * self.profile.velocity(t)
    }
}

/// What the end-effector must do.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum EndEffectorTask<P: Point = Vec2> {
    /// Stay where it starts (the RL training and test episodes).
    Hold,
    /// Follow a straight line (the dynamic scenario E5).
    Line(LineTrajectory<P>),
}

/// How an obstacle moves.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(tag = "kind", rename_all = "kebab-case", deny_unknown_fields, bound(deserialize = "C: Coords"))]
pub enum ObstacleMotion<C: Coords = [Real; 2]> {
    /// At rest.
    Static {
        /// Position, m.
        #[serde(deserialize_with = "crate::kind::exact_coords")]
        position: C,
    },
    /// From `start` to `end` at constant speed over `duration` s, then at rest.
    Linear {
        /// Start, m.
        #[serde(deserialize_with = "crate::kind::exact_coords")]
        start: C,
        /// End, m.
        #[serde(deserialize_with = "crate::kind::exact_coords")]
        end: C,
        /// Travel time, s.
        duration: Real,
    },
    /// From `start` to `end` on an LSPB profile.
    Lspb {
        /// Start, m.
        #[serde(deserialize_with = "crate::kind::exact_coords")]
        start: C,
        /// End, m.
        #[serde(deserialize_with = "crate::kind::exact_coords")]
        end: C,
        /// Travel time, s.
        duration: Real,
        /// Blend time, s.
        blend: Real,
    },
}

impl<C: Coords> ObstacleMotion<C> {
    /// Checks durations and finiteness.
    ///
    /// # Errors
    /// [`Error::InvalidProfile`] for a bad duration or blend, [`Error::InvalidScenario`] for a non-finite point.
    pub fn validate(&self) -> Result<()> {
        let finite = |p: &C| p.point().is_finite();
        match self {
            ObstacleMotion::Static { position } => {
                if !finite(position) {
                    return Err(Error::InvalidScenario { message: "obstacle position is not finite".into() });
                }
            }
            ObstacleMotion::Linear { start, end, duration } => {
                if !finite(start) || !finite(end) {
                    return Err(Error::InvalidScenario { message: "obstacle path is not finite".into() });
                }
                if !(duration.is_finite() && *duration > 0.0) {
                    return Err(Error::InvalidProfile {
                        field: "duration",
                        value: *duration,
                        reason: "must be finite and > 0",
                    });
                }
            }
            ObstacleMotion::Lspb { start, end, duration, blend } => {
                if !finite(start) || !finite(end) {
                    return Err(Error::InvalidScenario { message: "obstacle path is not finite".into() });
                }
                LspbProfile::new(*duration, *blend)?;
            }
        }
        Ok(())
    }

    /// Velocity at time `t`, m/s (0 before the start and after the end of the motion).
    pub fn velocity(&self, t: Real) -> C::Point {
        let v = |p: &C| p.point();
        match self {
            ObstacleMotion::Static { .. } => C::Point::origin(),
            ObstacleMotion::Linear { start, end, duration } => {
                if (0.0..*duration).contains(&t) {
                    (v(end) - v(start)) / *duration
                } else {
                    C::Point::origin()
                }
            }
            ObstacleMotion::Lspb { start, end, duration, blend } => {
                let rate = LspbProfile::new(*duration, *blend).map(|p| p.velocity(t)).unwrap_or(0.0);
                (v(end) - v(start)) * rate
            }
        }
    }

    /// Position at time `t`, m.
    pub fn position(&self, t: Real) -> C::Point {
        let v = |p: &C| p.point();
        match self {
            ObstacleMotion::Static { position } => v(position),
            ObstacleMotion::Linear { start, end, duration } => {
                let s = (t / duration).clamp(0.0, 1.0);
                v(start) + (v(end) - v(start)) * s
            }
            ObstacleMotion::Lspb { start, end, duration, blend } => {
                let s = LspbProfile::new(*duration, *blend).map(|p| p.position(t)).unwrap_or(1.0);
                v(start) + (v(end) - v(start)) * s
            }
        }
    }
}
