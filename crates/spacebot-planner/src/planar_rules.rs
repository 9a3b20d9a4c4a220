//! The planar robot's episode rules of SPEC section 8 that the seam ([`crate::kind::Planar`]) and the
//! generators ([`crate::episodes`], [`crate::moving`]) share: the base pose, `q_m0`, and the
//! self-intersection test. A leaf module: it depends on no other module of the crate.

use spacebot_dyn::Frames;
use spacebot_dyn::math::{Real, Vec2};

/// The paper's initial configuration `q_m0 = [-45, -90, 45]` deg, the centre of `near-start`.
pub const Q_M0_DEG: [Real; 3] = [-45.0, -90.0, 45.0];

/// The paper's base pose for test episodes.
pub const BASE: [Real; 3] = [-0.2, 0.0, 0.0];

/// Distance from `p` to segment `[a, b]`.
fn point_segment(p: Vec2, a: Vec2, b: Vec2) -> Real {
    let ab = b - a;
    let len2 = ab.norm_squared();
    let t = if len2 > 0.0 { ((p - a).dot(&ab) / len2).clamp(0.0, 1.0) } else { 0.0 };
    (p - (a + ab * t)).norm()
}

/// Distance between segments `[a, b]` and `[c, d]` (0 when they cross).
pub(crate) fn segment_distance(a: Vec2, b: Vec2, c: Vec2, d: Vec2) -> Real {
    let orient = |p: Vec2, q: Vec2, r: Vec2| spacebot_dyn::math::cross(q - p, r - p);
    let (o1, o2, o3, o4) = (orient(a, b, c), orient(a, b, d), orient(c, d, a), orient(c, d, b));
    if o1 * o2 < 0.0 && o3 * o4 < 0.0 {
        return 0.0;
    }
    point_segment(a, c, d).min(point_segment(b, c, d)).min(point_segment(c, a, b)).min(point_segment(d, a, b))
}

/// Distance from `p` to the base square (0 inside).
fn point_base(p: Vec2, frames: &Frames, half: Real) -> Real {
    let local = spacebot_dyn::math::rotate(-frames.base.z, p - frames.base_position());
    let q = Vec2::new((local.x.abs() - half).max(0.0), (local.y.abs() - half).max(0.0));
    q.norm()
}

/// The self-intersection rule of SPEC section 8 (3-joint arms): links 1 and 3 closer than 0.01 m, or
/// joint 2, joint 3 or the end-effector within 0.01 m of the base square.
pub fn self_intersects(frames: &Frames, base_half_size: Real) -> bool {
    const GAP: Real = 0.01;
    let n = frames.joint_origin.len();
    if n >= 3 {
        let (a, b) = frames.link_segment(1);
        let (c, d) = frames.link_segment(3);
        if segment_distance(a, b, c, d) < GAP {
            return true;
        }
    }
    let mut points: Vec<Vec2> = frames.joint_origin.iter().skip(1).copied().collect();
    points.push(frames.end_effector);
    points.iter().any(|p| point_base(*p, frames, base_half_size) < GAP)
}
