//! The relaxed regime (SPEC section 11, issue 35): the end-effector may leave its reference within a
//! tube of radius `delta`, so that the robot never has to touch an obstacle.
//!
//! A relaxed command is the pair (`phi_dot`, `v_dev`). Mode (b) then tracks the shifted reference
//! `x_des + s`, with the shift's rate `s_dot = v_dev` held over the period, so that `K_e` does not pull a
//! chosen deviation back; the deviation is measured against `x_des` at every integrator sub-step. At
//! `delta = 0` no shift is ever applied and every run is the null-space regime's, bit for bit.
//!
//! Relaxed success (for `delta > 0`):
//! * a task that moves: nothing collides, the deviation stays within the tube, and the end-effector is
//!   within [`RETURN_TOLERANCE`] of the path's end no later than [`SETTLING_TIME`] after the profile
//!   ends (the scenario's steps are extended to cover it, [`crate::Scenario::with_delta`]);
//! * the hold task: at the first sub-step where every clearance exceeds `d_s` and the deviation is at
//!   most [`RETURN_TOLERANCE`], the tube held until then. "Cleared" (every clearance above `d_s`, the
//!   deviation anywhere in the tube) is reported apart, because pushing the end-effector away is not
//!   success.

use spacebot_dyn::math::{Real, Vec2};

use crate::error::{Error, Result};

/// The largest tube a scenario or a command line accepts, m: half a link of the paper's robot. A wider
/// tube is no longer a path with a tolerance.
pub const MAX_DELTA: Real = 0.05;

/// The bound of the deviation's rate `|v_dev|`, m/s: 20 mm/s, twice the end-effector's top speed on
/// E5's line, so that a 10 mm tube is crossed in half a second.
pub const V_DEV_MAX: Real = 0.02;

/// How close to the reference counts as back on the path, m (1 mm).
pub const RETURN_TOLERANCE: Real = 0.001;

/// The time a task that moves has after its profile ends to come back to the path's end, s; the same
/// for every method.
pub const SETTLING_TIME: Real = 5.0;

/// The rounding allowed on the tube: the test is deviation `<= delta + TUBE_TOLERANCE` at every
/// sub-step, m.
pub const TUBE_TOLERANCE: Real = 1e-6;

/// Checks a tube radius: finite, `>= 0` and at most [`MAX_DELTA`].
///
/// # Errors
/// [`Error::InvalidScenario`] naming the value.
pub fn check_delta(delta: Real) -> Result<()> {
    if !(delta.is_finite() && (0.0..=MAX_DELTA).contains(&delta)) {
        return Err(Error::InvalidScenario {
            message: format!(
                "the tube delta = {delta} m must be finite, >= 0 and at most {MAX_DELTA} m ({} mm)",
                MAX_DELTA * 1e3
            ),
        });
    }
    Ok(())
}

/// A tube given in millimetres (the command lines' `--tube-mm`), in metres, checked.
///
/// # Errors
/// As [`check_delta`], naming the value in millimetres.
pub fn delta_from_mm(mm: Real) -> Result<Real> {
    let delta = mm * 1e-3;
    check_delta(delta).map_err(|_| Error::InvalidScenario {
        message: format!(
            "--tube-mm {mm} must be finite, >= 0 and at most {} (the tube's radius in mm)",
            MAX_DELTA * 1e3
        ),
    })?;
    Ok(delta)
}

/// `v` scaled down to the rate bound [`V_DEV_MAX`] if it is longer (a non-finite `v` is refused by the
/// simulator before this).
pub fn clamp_rate<P: crate::kind::Point>(v: P) -> P {
    let norm = v.length();
    if norm > V_DEV_MAX { v * (V_DEV_MAX / norm) } else { v }
}

/// The shift rate `v_dev` of rate index `choice` (m/s) at the shift `shift` (m) for a control period
/// of `dt` s: 0 is the return drive, `-shift / dt` scaled down to [`V_DEV_MAX`] (at the bound's rate,
/// never past the path); `j` in `1..=directions` is the bound's rate at the angle `2 pi (j - 1) /
/// directions` from +x. The grid of the relaxed planners' searches.
pub fn shift_rate(choice: u8, directions: usize, shift: Vec2, dt: Real) -> Vec2 {
    if choice == 0 || directions == 0 {
        return clamp_rate(-shift / dt);
    }
    let angle = std::f64::consts::TAU * Real::from(choice - 1) / directions as Real;
    Vec2::new(angle.cos(), angle.sin()) * V_DEV_MAX
}

/// The shift directions of a spatial robot's relaxed searches: the six axis directions, `+x`, `+y`,
/// `+z`, `-x`, `-y`, `-z` (the octahedron's vertices, as the plane's four are the square's).
pub const SPATIAL_DIRECTIONS: usize = 6;

/// The number of shift directions a search of `planar` directions in the plane takes on a robot of
/// kind `K`: `planar` in the plane; in space [`SPATIAL_DIRECTIONS`] (none stays none).
pub fn directions_for<K: crate::kind::RobotKind>(planar: usize) -> usize {
    use crate::kind::Point;
    if K::Point::DIM == 2 || planar == 0 { planar } else { SPATIAL_DIRECTIONS }
}

/// [`shift_rate`] for a kind of robot: the return drive in any dimension; the directions are the
/// plane's evenly spaced ones, or in space the axes ([`SPATIAL_DIRECTIONS`]: direction `j` is axis
/// `(j - 1) mod 3`, positive for `j <= 3`), at the bound's rate.
///
/// # Errors
/// [`Error::InvalidScenario`] for a direction (`choice > 0` with `directions > 0`) of a spatial search
/// whose `directions` is not [`SPATIAL_DIRECTIONS`], or a choice beyond them.
pub fn shift_rate_in<K: crate::kind::RobotKind>(
    choice: u8,
    directions: usize,
    shift: K::Point,
    dt: Real,
) -> Result<K::Point> {
    use crate::kind::{Coords, Point};
    if choice == 0 || directions == 0 {
        return Ok(clamp_rate(-shift / dt));
    }
    let c = shift.coords();
    if c.len() == 2 {
        let rate = shift_rate(choice, directions, Vec2::new(c[0], c[1]), dt);
        return Ok(K::Coords::from_slice(rate.as_slice()).map_or_else(K::Point::origin, |r| r.point()));
    }
    let index = usize::from(choice - 1);
    if directions != SPATIAL_DIRECTIONS || index >= SPATIAL_DIRECTIONS {
        return Err(Error::InvalidScenario {
            message: format!(
                "a {} robot's shift directions are the {SPATIAL_DIRECTIONS} axis directions (directions = \
                 {SPATIAL_DIRECTIONS}, or 0 for the return drive only), not direction {choice} of {directions}",
                K::NAME
            ),
        });
    }
    let sign = if index < 3 { V_DEV_MAX } else { -V_DEV_MAX };
    Ok(K::Point::from_fn(|d| if d == index % 3 { sign } else { 0.0 }))
}

/// What a safety filter did over a run ([`crate::NullSpacePolicy::filter_counts`]): control periods,
/// those where it changed the nominal command, those it solved only with slacks on its hard barriers,
/// and those where even that failed (it then commanded the safest fallback).
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
pub struct FilterCounts {
    /// Control periods filtered.
    pub periods: usize,
    /// Periods in which the filter changed the nominal command.
    pub interventions: usize,
    /// Periods whose hard barriers could be met only with slacks (the QP re-solved with L1 and
    /// quadratic slacks).
    pub slackened: usize,
    /// Periods where even the slackened problem failed.
    pub failed: usize,
    /// Periods whose first solution the filter's look-ahead through the model rejected (the
    /// linearization let a clearance fall through its floor) and solved again with tighter barriers.
    #[serde(default)]
    pub corrected: usize,
}
