//! Figures of a simulated run (PNG, SVG or an RGB buffer via plotters): the robot drawn at intervals, fading
//! with time, with the obstacle and end-effector paths; and the clearance of every component against time
//! with `d_s`. `cargo xtask simulate` and `reproduce` write it; the Python environment renders it.

pub mod spatial;

pub use spatial::{spatial_run_figure, spatial_run_figure_rgb, spatial_views};

/// What can go wrong drawing a figure.
#[derive(Debug, thiserror::Error)]
pub enum Error {
    /// The trace lacks a column the figure draws.
    #[error("trace has no column `{0}`")]
    MissingColumn(String),
    /// The drawing backend failed (a file that cannot be written, a buffer of the wrong size).
    #[error("drawing the figure: {0}")]
    Draw(String),
}

/// The result type of `spacebot-plot`.
pub type Result<T> = std::result::Result<T, Error>;

fn draw_error(e: impl std::fmt::Display) -> Error {
    Error::Draw(e.to_string())
}
use nalgebra::Vector3;
use plotters::prelude::*;
use spacebot_dyn::math::JointVector;
use spacebot_dyn::{FreeFloatingRobot, RobotState};
use spacebot_planner::Trace;

fn column(trace: &Trace, name: &str) -> Result<Vec<f64>> {
    trace.column(name).ok_or_else(|| Error::MissingColumn(name.into()))
}

/// DejaVu Sans (its licence is `assets/DejaVuSans-LICENSE.txt`), embedded so that text in the figures
/// needs no system fonts.
const FONT: &[u8] = include_bytes!("../assets/DejaVuSans.ttf");

/// Registers the embedded font as `sans-serif` (once per process).
pub fn register_font() -> Result<()> {
    static REGISTERED: std::sync::OnceLock<bool> = std::sync::OnceLock::new();
    let ok = *REGISTERED.get_or_init(|| plotters::style::register_font("sans-serif", FontStyle::Normal, FONT).is_ok());
    if ok { Ok(()) } else { Err(Error::Draw("the embedded font could not be loaded".into())) }
}

/// Writes the two-panel figure of `trace` to `path`: PNG for a `.png` path, SVG otherwise.
pub fn run_figure(
    trace: &Trace,
    robot: &FreeFloatingRobot,
    obstacles: usize,
    safe_distance: f64,
    path: &std::path::Path,
) -> Result<()> {
    register_font()?;
    let size = (1200, 560);
    if path.extension().is_some_and(|e| e == "png") {
        draw(BitMapBackend::new(path, size).into_drawing_area(), trace, robot, obstacles, safe_distance)
    } else {
        draw(SVGBackend::new(path, size).into_drawing_area(), trace, robot, obstacles, safe_distance)
    }
}

/// The same figure as [`run_figure`], `width x height` pixels, as an RGB buffer (row-major, 3 bytes a
/// pixel): what Gymnasium's `render_mode="rgb_array"` returns.
///
/// # Errors
/// As [`run_figure`]; [`Error::Draw`] for a size below 200 x 100 pixels.
pub fn run_figure_rgb(
    trace: &Trace,
    robot: &FreeFloatingRobot,
    obstacles: usize,
    safe_distance: f64,
    width: u32,
    height: u32,
) -> Result<Vec<u8>> {
    rgb((width, height), (200, 100), |root| draw(root, trace, robot, obstacles, safe_distance))
}

/// A `width x height` RGB buffer (row-major, 3 bytes a pixel) drawn by `paint`, refused below
/// `minimum` pixels.
pub(crate) fn rgb(
    (width, height): (u32, u32),
    minimum: (u32, u32),
    paint: impl FnOnce(DrawingArea<BitMapBackend<'_>, plotters::coord::Shift>) -> Result<()>,
) -> Result<Vec<u8>> {
    if width < minimum.0 || height < minimum.1 {
        return Err(Error::Draw(format!(
            "a figure of {width} x {height} pixels is too small (at least {} x {})",
            minimum.0, minimum.1
        )));
    }
    register_font()?;
    let mut buffer = vec![0u8; width as usize * height as usize * 3];
    paint(BitMapBackend::with_buffer(&mut buffer, (width, height)).into_drawing_area())?;
    Ok(buffer)
}

fn draw<DB: DrawingBackend>(
    root: DrawingArea<DB, plotters::coord::Shift>,
    trace: &Trace,
    robot: &FreeFloatingRobot,
    obstacles: usize,
    safe_distance: f64,
) -> Result<()>
where
    DB::ErrorType: 'static,
{
    let joints = robot.joints();
    root.fill(&WHITE).map_err(draw_error)?;
    let (left, right) = root.split_horizontally(root.dim_in_pixel().0 / 2);
    let rows = trace.rows();
    let xb = column(trace, "x_b")?;
    let yb = column(trace, "y_b")?;
    let th = column(trace, "theta_b")?;
    let q: Vec<Vec<f64>> = (1..=joints).map(|j| column(trace, &format!("q{j}"))).collect::<Result<_>>()?;
    let xe = column(trace, "x_e")?;
    let ye = column(trace, "y_e")?;
    let xd = column(trace, "x_e_des")?;
    let yd = column(trace, "y_e_des")?;
    // The robot of row i, rebuilt by forward kinematics from the recorded base pose and joint angles.
    let chain = |i: usize| -> Vec<(f64, f64)> {
        let state = RobotState::new(
            Vector3::new(xb[i], yb[i], th[i]),
            JointVector::from_iterator(joints, q.iter().map(|c| c[i])),
        );
        let Ok(frames) = robot.frames(&state) else { return Vec::new() };
        let mut pts = vec![(xb[i], yb[i]), (frames.frame0.x, frames.frame0.y)];
        pts.extend(frames.joint_origin.iter().map(|p| (p.x, p.y)));
        pts.push((frames.end_effector.x, frames.end_effector.y));
        pts
    };
    let mut xs: Vec<f64> = Vec::new();
    let mut ys: Vec<f64> = Vec::new();
    for i in 0..rows {
        for (x, y) in chain(i) {
            xs.push(x);
            ys.push(y);
        }
        // The base square reaches sqrt(2) * 0.05 m from its centre.
        xs.extend([xb[i] - 0.071, xb[i] + 0.071]);
        ys.extend([yb[i] - 0.071, yb[i] + 0.071]);
    }
    for k in 1..=obstacles {
        xs.extend(column(trace, &format!("ox{k}"))?);
        ys.extend(column(trace, &format!("oy{k}"))?);
    }
    let (x0, x1) = bounds(&xs);
    let (y0, y1) = bounds(&ys);
    let span = (x1 - x0).max(y1 - y0) * 1.1 + 0.02;
    let (cx, cy) = ((x0 + x1) / 2.0, (y0 + y1) / 2.0);
    let mut chart = ChartBuilder::on(&left)
        .margin(20)
        .caption(
            "robot (darker = later), end-effector (red) and its line (black), obstacle (magenta)",
            ("sans-serif", 14),
        )
        .x_label_area_size(30)
        .y_label_area_size(50)
        .build_cartesian_2d(cx - span / 2.0..cx + span / 2.0, cy - span / 2.0..cy + span / 2.0)
        .map_err(draw_error)?;
    chart.configure_mesh().disable_mesh().x_desc("x [m]").y_desc("y [m]").draw().map_err(draw_error)?;
    let frames = 12.min(rows.max(1));
    for f in 0..frames {
        let i = if frames > 1 { f * (rows - 1) / (frames - 1) } else { 0 };
        let shade = 0.15 + 0.85 * f as f64 / (frames.max(2) - 1) as f64;
        let colour = RGBColor((40.0 + 180.0 * (1.0 - shade)) as u8, (90.0 + 140.0 * (1.0 - shade)) as u8, 200);
        chart.draw_series(LineSeries::new(chain(i), colour.stroke_width(2))).map_err(draw_error)?;
        // The base square (half-size 0.05 m), rotated with the base.
        let (c, sn) = (th[i].cos(), th[i].sin());
        let corner = |u: f64, v: f64| (xb[i] + 0.05 * (c * u - sn * v), yb[i] + 0.05 * (sn * u + c * v));
        let square =
            vec![corner(-1.0, -1.0), corner(1.0, -1.0), corner(1.0, 1.0), corner(-1.0, 1.0), corner(-1.0, -1.0)];
        chart.draw_series(LineSeries::new(square, colour.stroke_width(1))).map_err(draw_error)?;
    }
    chart.draw_series(LineSeries::new((0..rows).map(|i| (xd[i], yd[i])), BLACK.stroke_width(1))).map_err(draw_error)?;
    chart.draw_series(LineSeries::new((0..rows).map(|i| (xe[i], ye[i])), RED.stroke_width(1))).map_err(draw_error)?;
    for k in 1..=obstacles {
        let ox = column(trace, &format!("ox{k}"))?;
        let oy = column(trace, &format!("oy{k}"))?;
        chart
            .draw_series(LineSeries::new((0..rows).map(|i| (ox[i], oy[i])), MAGENTA.stroke_width(1)))
            .map_err(draw_error)?;
        let last = rows.saturating_sub(1);
        chart
            .draw_series(std::iter::once(Circle::new((ox[last], oy[last]), 4, MAGENTA.filled())))
            .map_err(draw_error)?;
    }
    clearance_panel(&right, trace, joints + 1, safe_distance)?;
    root.present().map_err(draw_error)?;
    Ok(())
}

/// The clearance of each of `components` components (the base and the links) against time, clipped
/// to 0.1 m for readability, with the safe distance dashed.
fn clearance_panel<DB: DrawingBackend>(
    area: &DrawingArea<DB, plotters::coord::Shift>,
    trace: &Trace,
    components: usize,
    safe_distance: f64,
) -> Result<()>
where
    DB::ErrorType: 'static,
{
    let t = column(trace, "t")?;
    let rows = trace.rows();
    let names: Vec<String> = std::iter::once("clearance_base".to_string())
        .chain((1..components).map(|j| format!("clearance_link{j}")))
        .collect();
    let t_end = t.last().copied().unwrap_or(1.0).max(1e-6);
    let mut chart = ChartBuilder::on(area)
        .margin(20)
        .caption("clearance to the nearest obstacle (clipped at 0.1 m); d_s dashed", ("sans-serif", 14))
        .x_label_area_size(30)
        .y_label_area_size(50)
        .build_cartesian_2d(0.0..t_end, 0.0..0.1)
        .map_err(draw_error)?;
    chart.configure_mesh().x_desc("t [s]").y_desc("clearance [m]").draw().map_err(draw_error)?;
    let palette = [BLACK, BLUE, GREEN, RED, CYAN, MAGENTA, RGBColor(255, 140, 0), RGBColor(128, 0, 128)];
    for (k, name) in names.iter().enumerate() {
        let c = column(trace, name)?;
        let colour = palette[k % palette.len()];
        let label = name.trim_start_matches("clearance_").to_string();
        chart
            .draw_series(LineSeries::new((0..rows).map(|i| (t[i], c[i].min(0.1))), colour.stroke_width(2)))
            .map_err(draw_error)?
            .label(label)
            .legend(move |(x, y)| PathElement::new(vec![(x, y), (x + 20, y)], colour.stroke_width(2)));
    }
    chart
        .draw_series(DashedLineSeries::new([(0.0, safe_distance), (t_end, safe_distance)], 6, 4, BLACK.stroke_width(1)))
        .map_err(draw_error)?;
    chart.configure_series_labels().border_style(BLACK).background_style(WHITE.mix(0.8)).draw().map_err(draw_error)?;
    Ok(())
}

fn bounds(v: &[f64]) -> (f64, f64) {
    let lo = v.iter().copied().filter(|x| x.is_finite()).fold(f64::INFINITY, f64::min);
    let hi = v.iter().copied().filter(|x| x.is_finite()).fold(f64::NEG_INFINITY, f64::max);
    if lo.is_finite() { (lo, hi) } else { (0.0, 1.0) }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn embedded_font_measures_text() {
        register_font().unwrap();
        let font: FontDesc<'_> = ("sans-serif", 12.0).into_font();
        let size = font.box_size("0.05");
        assert!(size.is_ok(), "{size:?}");
        let circle_backend_dir = std::env::temp_dir().join("spacebot-font-test.png");
        let root = BitMapBackend::new(&circle_backend_dir, (100, 100)).into_drawing_area();
        root.fill(&WHITE).unwrap();
        let r = root.draw(&Circle::new((50, 50), 4, MAGENTA.filled()));
        assert!(r.is_ok(), "{r:?}");
        let r = root.draw(&Text::new("abc", (10, 10), ("sans-serif", 12.0).into_font()));
        assert!(r.is_ok(), "{r:?}");
    }
}
