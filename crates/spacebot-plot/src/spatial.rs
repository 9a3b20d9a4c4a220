//! The figures of a spatial robot: three orthographic views (front x-z, side y-z, top x-y) with the link
//! capsules, the base box, the joints, the end-effector and sphere obstacles, to equal scale; of one
//! configuration, or of a run (the robot at five times, fading with time, the paths of the
//! end-effector, its reference and the obstacles, and the clearances against time).

use plotters::prelude::*;
use spacebot_dyn::math::{Iso3, JointVector, Quat, Real, Vec3};
use spacebot_dyn::spatial::{Shape, SpatialFrames, SpatialRobot, SpatialState};
use spacebot_planner::Trace;

use crate::{Error, Result, column, draw_error, register_font};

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
    let snapshots = [(frames.clone(), 1.0)];
    let obstacles: Vec<(Vec3, Real, f64)> = obstacles.iter().map(|(c, r)| (*c, *r, 0.8)).collect();
    let scene = Scene { robot, snapshots: &snapshots, obstacles: &obstacles, paths: &[] };
    if path.extension().is_some_and(|e| e == "png") {
        let root = BitMapBackend::new(path, size).into_drawing_area();
        root.fill(&WHITE).map_err(draw_error)?;
        draw_views(&root, &scene)?;
        root.present().map_err(draw_error)
    } else {
        let root = SVGBackend::new(path, size).into_drawing_area();
        root.fill(&WHITE).map_err(draw_error)?;
        draw_views(&root, &scene)?;
        root.present().map_err(draw_error)
    }
}

/// The state of row `i` of a spatial run's trace (SPEC section 12's columns).
///
/// # Errors
/// [`Error::MissingColumn`] for a trace without them.
pub fn trace_state(trace: &Trace, i: usize, joints: usize) -> Result<SpatialState> {
    let columns = trace.columns();
    let row = trace.row(i);
    let at = |name: &str| {
        columns.iter().position(|c| c == name).map(|k| row[k]).ok_or_else(|| Error::MissingColumn(name.into()))
    };
    let rotation = Quat::from_quaternion(nalgebra::Quaternion::new(at("qw_b")?, at("qx_b")?, at("qy_b")?, at("qz_b")?));
    let base = Iso3::from_parts(Vec3::new(at("x_b")?, at("y_b")?, at("z_b")?).into(), rotation);
    let mut q = JointVector::zeros(joints);
    for j in 0..joints {
        q[j] = at(&format!("q{}", j + 1))?;
    }
    Ok(SpatialState::new(base, q))
}

/// Writes the figure of a spatial run to `path` (PNG for `.png`, SVG otherwise): on top the three
/// views with the robot at five times (fading towards the start), each obstacle where it was then (of
/// radius `radii[k]`), and the paths of the end-effector (blue), its reference (black) and the
/// obstacles (magenta); below, every component's clearance against time with `d_s` dashed.
///
/// # Errors
/// [`Error::MissingColumn`] for a trace without SPEC section 12's columns; [`Error::Draw`] if the file
/// cannot be written.
pub fn spatial_run_figure(
    trace: &Trace,
    robot: &SpatialRobot,
    radii: &[Real],
    safe_distance: Real,
    path: &std::path::Path,
) -> Result<()> {
    register_font()?;
    let parts = ScenePartsOf::of(trace, robot, radii)?;
    let scene = parts.scene(robot);
    let size = (1500, 1000);
    if path.extension().is_some_and(|e| e == "png") {
        let root = BitMapBackend::new(path, size).into_drawing_area();
        run_panels(&root, &scene, trace, robot.bodies(), safe_distance)
    } else {
        let root = SVGBackend::new(path, size).into_drawing_area();
        run_panels(&root, &scene, trace, robot.bodies(), safe_distance)
    }
}

/// The figure of [`spatial_run_figure`], `width x height` pixels, as an RGB buffer (row-major, 3
/// bytes a pixel): what Gymnasium's `render_mode="rgb_array"` returns for a spatial run.
///
/// # Errors
/// As [`spatial_run_figure`]; [`Error::Draw`] for a size below 300 x 200 pixels.
pub fn spatial_run_figure_rgb(
    trace: &Trace,
    robot: &SpatialRobot,
    radii: &[Real],
    safe_distance: Real,
    width: u32,
    height: u32,
) -> Result<Vec<u8>> {
    let parts = ScenePartsOf::of(trace, robot, radii)?;
    let scene = parts.scene(robot);
    crate::rgb((width, height), (300, 200), |root| run_panels(&root, &scene, trace, robot.bodies(), safe_distance))
}

/// What a run's figure draws: five snapshots of the arm and the obstacles, and the paths.
struct ScenePartsOf {
    snapshots: Vec<(SpatialFrames, f64)>,
    obstacles: Vec<(Vec3, Real, f64)>,
    paths: Vec<(Vec<Vec3>, RGBColor)>,
}

impl ScenePartsOf {
    fn of(trace: &Trace, robot: &SpatialRobot, radii: &[Real]) -> Result<Self> {
        let rows = trace.rows();
        let n = robot.joints();
        let mut snapshots = Vec::new();
        let mut obstacles = Vec::new();
        let picks: Vec<usize> = if rows == 0 { Vec::new() } else { (0..5).map(|k| k * (rows - 1) / 4).collect() };
        let centre = |k: usize, i: usize| -> Result<Vec3> {
            let c = |a: &str| column(trace, &format!("o{a}{}", k + 1)).map(|v| v[i]);
            Ok(Vec3::new(c("x")?, c("y")?, c("z")?))
        };
        for (m, &i) in picks.iter().enumerate() {
            let alpha = 0.2 + 0.8 * m as f64 / 4.0;
            let frames = robot.frames(&trace_state(trace, i, n)?).map_err(|e| Error::Draw(e.to_string()))?;
            snapshots.push((frames, alpha));
            for (k, r) in radii.iter().enumerate() {
                obstacles.push((centre(k, i)?, *r, 0.8 * alpha));
            }
        }
        // The path of the columns `{prefix}x{suffix}`, `{prefix}y{suffix}`, `{prefix}z{suffix}`.
        let series = |prefix: &str, suffix: &str| -> Result<Vec<Vec3>> {
            let c = |a: &str| column(trace, &format!("{prefix}{a}{suffix}"));
            let (x, y, z) = (c("x")?, c("y")?, c("z")?);
            Ok((0..rows).map(|i| Vec3::new(x[i], y[i], z[i])).collect())
        };
        let mut paths = vec![(series("", "_e_des")?, BLACK), (series("", "_e")?, BLUE)];
        for k in 0..radii.len() {
            paths.push((series("o", &(k + 1).to_string())?, MAGENTA));
        }
        Ok(Self { snapshots, obstacles, paths })
    }

    fn scene<'a>(&'a self, robot: &'a SpatialRobot) -> Scene<'a> {
        Scene { robot, snapshots: &self.snapshots, obstacles: &self.obstacles, paths: &self.paths }
    }
}

fn run_panels<DB: DrawingBackend>(
    root: &DrawingArea<DB, plotters::coord::Shift>,
    scene: &Scene<'_>,
    trace: &Trace,
    components: usize,
    safe_distance: Real,
) -> Result<()>
where
    DB::ErrorType: 'static,
{
    root.fill(&WHITE).map_err(draw_error)?;
    let (top, bottom) = root.split_vertically(540);
    draw_views(&top, scene)?;
    crate::clearance_panel(&bottom, trace, components, safe_distance)?;
    root.present().map_err(draw_error)
}

/// What the three views draw: the robot at some times with their opacities, the obstacles (centre,
/// radius, opacity) and paths.
struct Scene<'a> {
    robot: &'a SpatialRobot,
    snapshots: &'a [(SpatialFrames, f64)],
    obstacles: &'a [(Vec3, Real, f64)],
    paths: &'a [(Vec<Vec3>, RGBColor)],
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

fn draw_views<DB: DrawingBackend>(root: &DrawingArea<DB, plotters::coord::Shift>, scene: &Scene<'_>) -> Result<()>
where
    DB::ErrorType: 'static,
{
    let shapes: Vec<(Vec<(usize, Outline)>, f64)> =
        scene.snapshots.iter().map(|(frames, alpha)| (outlines(scene.robot, frames), *alpha)).collect();
    // One scale for every view: the bounding cube of everything drawn.
    let mut lo = Vec3::repeat(Real::INFINITY);
    let mut hi = Vec3::repeat(Real::NEG_INFINITY);
    let mut grow = |p: &Vec3, r: Real| {
        lo = lo.inf(&(p - Vec3::repeat(r)));
        hi = hi.sup(&(p + Vec3::repeat(r)));
    };
    for (_, outline) in shapes.iter().flat_map(|(outlines, _)| outlines) {
        match outline {
            Outline::Stadium { a, b, radius } => {
                grow(a, *radius);
                grow(b, *radius);
            }
            Outline::Corners(c) => c.iter().for_each(|p| grow(p, 0.0)),
        }
    }
    for (c, r, _) in scene.obstacles {
        grow(c, *r);
    }
    for (path, _) in scene.paths {
        path.iter().for_each(|p| grow(p, 0.0));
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
        for ((outlines, alpha), (frames, _)) in shapes.iter().zip(scene.snapshots) {
            for (k, outline) in outlines {
                let colour = Palette99::pick(*k).to_rgba();
                match outline {
                    Outline::Stadium { a, b, radius } => {
                        let polygon = stadium(project(a), project(b), *radius);
                        chart
                            .draw_series(std::iter::once(Polygon::new(polygon.clone(), colour.mix(0.35 * alpha))))
                            .map_err(draw_error)?;
                        let mut closed = polygon;
                        closed.push(closed[0]);
                        chart
                            .draw_series(std::iter::once(PathElement::new(closed, colour.mix(*alpha).stroke_width(1))))
                            .map_err(draw_error)?;
                    }
                    Outline::Corners(c) => {
                        for i in 0..8 {
                            for bit in [1, 2, 4] {
                                if i & bit == 0 {
                                    let edge = vec![project(&c[i]), project(&c[i | bit])];
                                    chart
                                        .draw_series(std::iter::once(PathElement::new(
                                            edge,
                                            BLACK.mix(*alpha).stroke_width(1),
                                        )))
                                        .map_err(draw_error)?;
                                }
                            }
                        }
                    }
                }
            }
            chart
                .draw_series(frames.joint_origin.iter().map(|p| Circle::new(project(p), 3, BLACK.mix(*alpha).filled())))
                .map_err(draw_error)?;
            let ee = frames.end_effector_position();
            chart
                .draw_series(std::iter::once(Cross::new(project(&ee), 6, BLUE.mix(*alpha).stroke_width(2))))
                .map_err(draw_error)?;
        }
        for (c, r, alpha) in scene.obstacles {
            let disc = stadium(project(c), project(c), *r);
            chart.draw_series(std::iter::once(Polygon::new(disc, RED.mix(*alpha)))).map_err(draw_error)?;
        }
        for (path, colour) in scene.paths {
            chart
                .draw_series(std::iter::once(PathElement::new(
                    path.iter().map(project).collect::<Vec<_>>(),
                    colour.stroke_width(1),
                )))
                .map_err(draw_error)?;
        }
    }
    Ok(())
}
