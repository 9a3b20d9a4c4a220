//! The figure of a spatial configuration: three orthographic views (front x-z, side y-z, top x-y) with
//! the link capsules, the base box, the joints, the end-effector and sphere obstacles, to equal scale.

use plotters::prelude::*;
use spacebot_dyn::math::{Real, Vec3};
use spacebot_dyn::spatial::{Shape, SpatialFrames, SpatialRobot};

use crate::{Result, draw_error, register_font};

/// The three views: the two world axes each one shows, and its title.
const VIEWS: [(usize, usize, &str); 3] = [(0, 2, "front (x-z)"), (1, 2, "side (y-z)"), (0, 1, "top (x-y)")];

/// One outline in world coordinates, drawn projected.
enum Outline {
    /// The stadium of a capsule seen from any axis: a segment and a radius (a sphere is a point).
    Stadium { a: Vec3, b: Vec3, radius: Real },
    /// A box's eight corners (drawn as its twelve edges).
    Corners([Vec3; 8]),
}

/// The projected outline of a stadium, a closed polygon.
fn stadium(a: (f64, f64), b: (f64, f64), r: f64) -> Vec<(f64, f64)> {
    let (dx, dy) = (b.0 - a.0, b.1 - a.1);
    let base = dy.atan2(dx);
    let arc = |c: (f64, f64), from: f64| {
        (0..=16).map(move |k| {
            let t = from + std::f64::consts::PI * k as f64 / 16.0;
            (c.0 + r * t.cos(), c.1 + r * t.sin())
        })
    };
    let half = std::f64::consts::FRAC_PI_2;
    arc(b, base - half).chain(arc(a, base + half)).collect()
}

/// Writes the three views of `frames` to `path` (PNG for `.png`, SVG otherwise). `obstacles` are
/// sphere centres and radii, m.
///
/// # Errors
/// [`crate::Error::Draw`] if the file cannot be written.
pub fn spatial_views(
    robot: &SpatialRobot,
    frames: &SpatialFrames,
    obstacles: &[(Vec3, Real)],
    path: &std::path::Path,
) -> Result<()> {
    register_font()?;
    let size = (1500, 540);
    if path.extension().is_some_and(|e| e == "png") {
        draw(BitMapBackend::new(path, size).into_drawing_area(), robot, frames, obstacles)
    } else {
        draw(SVGBackend::new(path, size).into_drawing_area(), robot, frames, obstacles)
    }
}

fn outlines(robot: &SpatialRobot, frames: &SpatialFrames) -> Vec<(usize, Outline)> {
    let mut out = Vec::new();
    for k in 0..robot.bodies() {
        for shape in robot.shapes(k) {
            let outline = match *shape {
                Shape::Capsule { a, b, radius } => {
                    Outline::Stadium { a: frames.point_on(k, &a), b: frames.point_on(k, &b), radius }
                }
                Shape::Sphere { center, radius } => {
                    let c = frames.point_on(k, &center);
                    Outline::Stadium { a: c, b: c, radius }
                }
                Shape::Cuboid { pose, half_extents } => {
                    let world = frames.body[k] * pose;
                    let mut corners = [Vec3::zeros(); 8];
                    for (i, corner) in corners.iter_mut().enumerate() {
                        let s = |bit: usize| if i & bit != 0 { 1.0 } else { -1.0 };
                        let local = Vec3::new(s(1) * half_extents.x, s(2) * half_extents.y, s(4) * half_extents.z);
                        *corner = world.transform_point(&local.into()).coords;
                    }
                    Outline::Corners(corners)
                }
            };
            out.push((k, outline));
        }
    }
    out
}

fn draw<DB: DrawingBackend>(
    root: DrawingArea<DB, plotters::coord::Shift>,
    robot: &SpatialRobot,
    frames: &SpatialFrames,
    obstacles: &[(Vec3, Real)],
) -> Result<()>
where
    DB::ErrorType: 'static,
{
    root.fill(&WHITE).map_err(draw_error)?;
    let shapes = outlines(robot, frames);
    // One scale for every view: the bounding cube of everything drawn.
    let mut lo = Vec3::repeat(Real::INFINITY);
    let mut hi = Vec3::repeat(Real::NEG_INFINITY);
    let mut grow = |p: &Vec3, r: Real| {
        lo = lo.inf(&(p - Vec3::repeat(r)));
        hi = hi.sup(&(p + Vec3::repeat(r)));
    };
    for (_, outline) in &shapes {
        match outline {
            Outline::Stadium { a, b, radius } => {
                grow(a, *radius);
                grow(b, *radius);
            }
            Outline::Corners(c) => c.iter().for_each(|p| grow(p, 0.0)),
        }
    }
    for (c, r) in obstacles {
        grow(c, *r);
    }
    let span = (hi - lo).max() * 1.1 + 1e-3;
    let centre = (hi + lo) * 0.5;
    let panels = root.split_evenly((1, 3));
    for (panel, (u, v, title)) in panels.iter().zip(VIEWS) {
        let range = |axis: usize| (centre[axis] - span / 2.0)..(centre[axis] + span / 2.0);
        let mut chart = ChartBuilder::on(panel)
            .caption(title, ("sans-serif", 20))
            .margin(12)
            .x_label_area_size(36)
            .y_label_area_size(50)
            .build_cartesian_2d(range(u), range(v))
            .map_err(draw_error)?;
        let names = ["x [m]", "y [m]", "z [m]"];
        chart
            .configure_mesh()
            .x_desc(names[u])
            .y_desc(names[v])
            .label_style(("sans-serif", 13))
            .draw()
            .map_err(draw_error)?;
        let project = |p: &Vec3| (p[u], p[v]);
        for (k, outline) in &shapes {
            let colour = Palette99::pick(*k).to_rgba();
            match outline {
                Outline::Stadium { a, b, radius } => {
                    let polygon = stadium(project(a), project(b), *radius);
                    chart
                        .draw_series(std::iter::once(Polygon::new(polygon.clone(), colour.mix(0.35))))
                        .map_err(draw_error)?;
                    let mut closed = polygon;
                    closed.push(closed[0]);
                    chart
                        .draw_series(std::iter::once(PathElement::new(closed, colour.stroke_width(1))))
                        .map_err(draw_error)?;
                }
                Outline::Corners(c) => {
                    for i in 0..8 {
                        for bit in [1, 2, 4] {
                            if i & bit == 0 {
                                let edge = vec![project(&c[i]), project(&c[i | bit])];
                                chart
                                    .draw_series(std::iter::once(PathElement::new(edge, BLACK.stroke_width(1))))
                                    .map_err(draw_error)?;
                            }
                        }
                    }
                }
            }
        }
        for (c, r) in obstacles {
            let disc = stadium(project(c), project(c), *r);
            chart.draw_series(std::iter::once(Polygon::new(disc, RED.mix(0.8)))).map_err(draw_error)?;
        }
        chart
            .draw_series(frames.joint_origin.iter().map(|p| Circle::new(project(p), 3, BLACK.filled())))
            .map_err(draw_error)?;
        let ee = frames.end_effector_position();
        chart.draw_series(std::iter::once(Cross::new(project(&ee), 6, BLUE.stroke_width(2)))).map_err(draw_error)?;
    }
    root.present().map_err(draw_error)?;
    Ok(())
}
