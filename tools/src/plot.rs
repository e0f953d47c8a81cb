//! PNG plots of drop tests: stacked time panels over a shared time axis, rotor orbits
//! (y against x) with the clearance circle drawn over them, and a campaign's
//! distributions against drop speed ([`band_panels`]: median lines with markers at the
//! points and their p10–p90 bands, log y axes where a value spans decades).
//!
//! Drawn with `plotters` on its bitmap backend; text is TrueType through fontconfig
//! (on Debian: `libfontconfig1-dev` to build, `fonts-dejavu-core` for a sans-serif
//! font at run time; `scripts/test-all.sh` installs both).
//!
//! Data are taken as they come from a drop file, so nothing here trusts them:
//! non-finite points (NaN, ±inf) are skipped and break the line there, a panel without
//! a finite point says "no data", and every failure is an `Err(String)` that names the
//! file and what is wrong, never a panic. On an error no plot is left at the path (a
//! half-drawn one is removed).
//!
//! Units are the caller's: times in seconds, values in whatever the axis label says
//! (e.g. "position (µm)").

use std::fmt::Display;
use std::path::Path;

use plotters::coord::types::RangedCoordf64;
use plotters::coord::Shift;
use plotters::prelude::*;
use plotters::style::text_anchor::{HPos, Pos, VPos};

/// Width of a [`time_panels`] plot, px.
pub const TIME_WIDTH_PX: u32 = 1200;
/// Height of one panel of a [`time_panels`] plot, px.
pub const PANEL_HEIGHT_PX: u32 = 300;
/// Height of the title strip at the top of a plot, px.
pub const TITLE_HEIGHT_PX: u32 = 40;
/// Extra height under the last panel of a [`time_panels`] plot for the "t (s)" axis
/// description, px (so that every panel's plotting area has the same height).
pub const TIME_AXIS_DESC_HEIGHT_PX: u32 = 25;
/// Width and height of an [`orbit`] plot, px.
pub const ORBIT_SIZE_PX: u32 = 800;
/// Most panels in one [`time_panels`] plot: more would make an image too tall to look
/// at (and to hold in memory) and is a caller's mistake.
pub const MAX_PANELS: usize = 32;
/// A run of finite points longer than this is decimated (first, min, max and last
/// point of each of `MAX_POINTS_PER_SERIES / 4` time buckets, about one bucket per
/// pixel column), so that a 60 000-sample series draws fast and looks the same.
pub const MAX_POINTS_PER_SERIES: usize = 4000;
/// Colours of the lines of a panel (and of the orbits), in order, as RGB; the `i`-th
/// series is drawn in `SERIES_COLOURS[i % SERIES_COLOURS.len()]`. Distinct on white
/// (the tab10 palette without its red, which is kept for reference lines, and grey).
pub const SERIES_COLOURS: [(u8, u8, u8); 8] = [
    (31, 119, 180),  // blue
    (255, 127, 14),  // orange
    (44, 160, 44),   // green
    (148, 103, 189), // purple
    (140, 86, 75),   // brown
    (227, 119, 194), // pink
    (188, 189, 34),  // olive
    (23, 190, 207),  // cyan
];
/// Colour of reference lines, RGB: the time marker and the clearance circle. No series
/// is drawn in it.
pub const REFERENCE_COLOUR: (u8, u8, u8) = (214, 39, 40);
/// Line width of an orbit plot's clearance circle, px.
pub const CLEARANCE_WIDTH_PX: u32 = 2;
/// Opacity of a [`band_panels`] band over white.
pub const BAND_OPACITY: f64 = 0.2;
/// Radius of a [`band_panels`] point marker, px.
pub const MARKER_RADIUS_PX: i32 = 3;
/// [`YScale::Auto`] draws a log axis when every value is positive and the largest is
/// more than this times the smallest.
pub const LOG_SPAN_RATIO: f64 = 30.0;

const FONT: &str = "sans-serif";
const TITLE_FONT_PX: u32 = 22;
const CAPTION_FONT_PX: u32 = 17;
const LABEL_FONT_PX: u32 = 13;
const DESC_FONT_PX: u32 = 15;
const NO_DATA_FONT_PX: u32 = 20;
/// Room left of a plotting area for the y tick labels and the y axis description.
const Y_LABEL_AREA_PX: u32 = 90;
/// Room under a plotting area for the x tick labels.
const X_LABEL_AREA_PX: u32 = 30;
const NO_DATA_GREY: RGBColor = RGBColor(110, 110, 110);

/// One line of a time plot.
///
/// `t_s[i]` (s) and `v[i]` (the panel's unit) are one point; both slices must have the
/// same length. Points where either is not finite are skipped and leave a gap.
pub struct Series<'a> {
    /// Name in the panel's legend (shown when the panel has more than one series).
    pub label: &'a str,
    /// Sample times, s.
    pub t_s: &'a [f64],
    /// Sample values, in the unit of the panel's `y_label`.
    pub v: &'a [f64],
}

/// One panel: a y axis with its label (with unit, e.g. "position (µm)") and lines.
///
/// Its y range is taken from its own finite data (5 % padding; a constant gets ±1
/// around its value); an empty panel (no series, or no finite point) draws "no data".
pub struct Panel<'a> {
    /// Caption above the panel.
    pub title: &'a str,
    /// Y axis description, with its unit.
    pub y_label: &'a str,
    /// The lines, drawn in [`SERIES_COLOURS`] order.
    pub series: Vec<Series<'a>>,
}

/// Height of a [`time_panels`] plot with `n_panels` panels, px: the title strip, 300 px
/// per panel (one "no data" panel when there are none) and the time axis description.
pub fn time_panels_height_px(n_panels: usize) -> u32 {
    let n = n_panels.clamp(1, MAX_PANELS) as u32;
    TITLE_HEIGHT_PX + PANEL_HEIGHT_PX * n + TIME_AXIS_DESC_HEIGHT_PX
}

/// A PNG (width 1200 px, 300 px per panel + margins) with the panels stacked over a
/// shared time axis "t (s)"; optional vertical marker line at `marker_t_s` (e.g. the
/// trigger, t = 0) drawn in every panel.
///
/// Stacked, because a drop is read by comparing channels at the same instant (position
/// against coil current against the trigger), so every panel has the same time range
/// (from the finite data of all panels, 5 % padding) and the same pixel columns. The
/// size is [`TIME_WIDTH_PX`] × [`time_panels_height_px`]. The marker is drawn in
/// [`REFERENCE_COLOUR`] when it is finite and inside the time range, else left out
/// (a trigger that was not found is no reason to fail the plot). With no panels a single
/// "no data" panel is drawn.
///
/// Errors: `path` not ending in `.png`, more than [`MAX_PANELS`] panels, a series whose
/// `t_s` and `v` differ in length, values too far apart to plot, or a failure to draw or
/// write the file; each message names the file.
pub fn time_panels(
    path: &Path,
    title: &str,
    panels: &[Panel<'_>],
    marker_t_s: Option<f64>,
) -> Result<(), PlotError> {
    x_panels(path, title, "t (s)", panels, marker_t_s)
}

/// As [`time_panels`], over another shared x axis described by `x_label` (each series'
/// `t_s` holds its x values): a campaign's figures against drop speed.
pub fn x_panels(
    path: &Path,
    title: &str,
    x_label: &str,
    panels: &[Panel<'_>],
    marker_t_s: Option<f64>,
) -> Result<(), PlotError> {
    if panels.len() > MAX_PANELS {
        return Err(fail(
            path,
            format!("{} panels, at most {MAX_PANELS} fit one plot", panels.len()),
        ));
    }
    for (i, panel) in panels.iter().enumerate() {
        for s in &panel.series {
            if s.t_s.len() != s.v.len() {
                return Err(fail(
                    path,
                    format!(
                        "panel {} \"{}\", series \"{}\": {} times but {} values",
                        i + 1,
                        panel.title,
                        s.label,
                        s.t_s.len(),
                        s.v.len()
                    ),
                ));
            }
        }
    }

    // Shared time range and each panel's value range, from the finite points.
    let mut t_extent = Extent::default();
    let mut y_extents = Vec::with_capacity(panels.len());
    for panel in panels {
        let mut y_extent = Extent::default();
        for s in &panel.series {
            for (&t, &v) in s.t_s.iter().zip(s.v) {
                if t.is_finite() && v.is_finite() {
                    t_extent.add(t);
                    y_extent.add(v);
                }
            }
        }
        y_extents.push(y_extent);
    }
    let t_range = axis_range(&t_extent, (0.0, 1.0)).map_err(|e| fail(path, format!("time {e}")))?;
    let mut y_ranges = Vec::with_capacity(panels.len());
    for (panel, e) in panels.iter().zip(&y_extents) {
        let r = axis_range(e, (-1.0, 1.0))
            .map_err(|e| fail(path, format!("panel \"{}\": {e}", panel.title)))?;
        y_ranges.push(r);
    }
    let marker = marker_t_s.filter(|m| m.is_finite() && *m >= t_range.0 && *m <= t_range.1);

    let height = time_panels_height_px(panels.len());
    render(path, TIME_WIDTH_PX, height, |root| {
        let (title_area, body) = root.split_vertically(TITLE_HEIGHT_PX);
        draw_title(&title_area, title).map_err(|e| fail(path, e))?;
        let n = panels.len().max(1);
        let breaks: Vec<u32> = (1..n).map(|i| PANEL_HEIGHT_PX * i as u32).collect();
        let areas = body.split_by_breakpoints::<u32, u32, _, _>([], breaks);
        if panels.is_empty() {
            let empty = Panel {
                title: "",
                y_label: "",
                series: Vec::new(),
            };
            if let Some(area) = areas.first() {
                draw_panel(area, &empty, t_range, (-1.0, 1.0), None, Some(x_label))
                    .map_err(|e| fail(path, e))?;
            }
            return Ok(());
        }
        for (i, ((panel, area), y_range)) in panels.iter().zip(&areas).zip(&y_ranges).enumerate() {
            let last = (i + 1 == n).then_some(x_label);
            draw_panel(area, panel, t_range, *y_range, marker, last)
                .map_err(|e| fail(path, format!("panel \"{}\": {e}", panel.title)))?;
        }
        Ok(())
    })
}

/// An orbit plot (square PNG 800x800): y against x for each (label, x, y), equal axis
/// scales, with the clearance circle of radius `clearance` drawn when given (same units
/// as x and y).
///
/// Equal scales, because an orbit is read as a shape: a round whirl must look round
/// and its distance to the clearance circle (centred on the origin, the bearing's
/// centre) must be true in every direction. The ranges cover the finite points and the
/// circle (5 % padding), and the longer one sets the scale. `unit` goes into the axis
/// descriptions "x (unit)" and "y (unit)". Orbits are drawn in [`SERIES_COLOURS`] order,
/// with a legend when there is more than one; the circle in [`REFERENCE_COLOUR`],
/// [`CLEARANCE_WIDTH_PX`] wide, drawn after (over) the orbits so that a trace along it
/// does not hide it. No finite point draws "no data".
///
/// Errors: `path` not ending in `.png`, an orbit whose x and y differ in length, a
/// clearance that is not a positive finite number (it is configuration, not data),
/// values too far apart to plot, or a failure to draw or write the file; each message
/// names the file.
pub fn orbit(
    path: &Path,
    title: &str,
    orbits: &[(&str, &[f64], &[f64])],
    clearance: Option<f64>,
    unit: &str,
) -> Result<(), PlotError> {
    orbit_within(path, title, orbits, clearance.map(Boundary::Circle), unit)
}

/// The limit an orbit is drawn against, in the plot's unit.
#[derive(Debug, Clone, Copy)]
pub enum Boundary<'a> {
    /// A circle of this radius (a race or bushing clearance).
    Circle(f64),
    /// A closed outline, such as the polygon of a planetary bearing's flats
    /// (`plant_model::bearing::BackupBearing::clearance_boundary`), with its nominal
    /// clearance for the label.
    Outline {
        clearance: f64,
        points: &'a [[f64; 2]],
    },
}

impl Boundary<'_> {
    fn clearance(&self) -> f64 {
        match self {
            Boundary::Circle(c) => *c,
            Boundary::Outline { clearance, .. } => *clearance,
        }
    }

    fn points(&self) -> Vec<(f64, f64)> {
        match self {
            Boundary::Circle(c) => (0..=720)
                .map(|i| {
                    let a = f64::from(i) * std::f64::consts::PI / 360.0;
                    (c * a.cos(), c * a.sin())
                })
                .collect(),
            Boundary::Outline { points, .. } => points.iter().map(|p| (p[0], p[1])).collect(),
        }
    }
}

/// [`orbit`] against any [`Boundary`]: a circle, or the polygon of a planetary bearing.
pub fn orbit_within(
    path: &Path,
    title: &str,
    orbits: &[(&str, &[f64], &[f64])],
    boundary: Option<Boundary<'_>>,
    unit: &str,
) -> Result<(), PlotError> {
    for (label, x, y) in orbits {
        if x.len() != y.len() {
            return Err(fail(
                path,
                format!(
                    "orbit \"{label}\": {} x values but {} y values",
                    x.len(),
                    y.len()
                ),
            ));
        }
    }
    if let Some(b) = &boundary {
        let c = b.clearance();
        if !(c.is_finite() && c > 0.0) {
            return Err(fail(
                path,
                format!("clearance {c} {unit} is not a positive finite number"),
            ));
        }
        if let Some(p) = b
            .points()
            .iter()
            .find(|p| !(p.0.is_finite() && p.1.is_finite()))
        {
            return Err(fail(
                path,
                format!(
                    "clearance outline point ({}, {}) {unit} is not finite",
                    p.0, p.1
                ),
            ));
        }
    }
    let outline: Option<(f64, Vec<(f64, f64)>)> = boundary.map(|b| (b.clearance(), b.points()));

    let mut x_extent = Extent::default();
    let mut y_extent = Extent::default();
    for (_, xs, ys) in orbits {
        for (&x, &y) in xs.iter().zip(ys.iter()) {
            if x.is_finite() && y.is_finite() {
                x_extent.add(x);
                y_extent.add(y);
            }
        }
    }
    let has_data = x_extent.get().is_some();
    if let Some((_, pts)) = &outline {
        for &(x, y) in pts {
            x_extent.add(x);
            y_extent.add(y);
        }
    }
    let x_range = axis_range(&x_extent, (-1.0, 1.0)).map_err(|e| fail(path, format!("x {e}")))?;
    let y_range = axis_range(&y_extent, (-1.0, 1.0)).map_err(|e| fail(path, format!("y {e}")))?;
    let x_desc = axis_desc("x", unit);
    let y_desc = axis_desc("y", unit);

    render(path, ORBIT_SIZE_PX, ORBIT_SIZE_PX, |root| {
        let (title_area, chart_area) = root.split_vertically(TITLE_HEIGHT_PX);
        draw_title(&title_area, title).map_err(|e| fail(path, e))?;

        let builder = || {
            let mut b = ChartBuilder::on(&chart_area);
            b.margin(15)
                .margin_right(30)
                .x_label_area_size(X_LABEL_AREA_PX + 20)
                .y_label_area_size(Y_LABEL_AREA_PX);
            b
        };
        // The plotting area is not square (label areas on two sides): measure it, then
        // widen the shorter range so that one unit is as many pixels along x as along y.
        let (pw, ph) = builder()
            .build_cartesian_2d(0.0..1.0, 0.0..1.0)
            .map_err(|e| fail(path, e))?
            .plotting_area()
            .dim_in_pixel();
        let (x_range, y_range) = equal_scale(x_range, y_range, pw.max(1), ph.max(1));
        let mut chart = builder()
            .build_cartesian_2d(x_range.0..x_range.1, y_range.0..y_range.1)
            .map_err(|e| fail(path, e))?;
        let x_fmt = |v: &f64| tick_label(*v, x_range.1 - x_range.0);
        let y_fmt = |v: &f64| tick_label(*v, y_range.1 - y_range.0);
        chart
            .configure_mesh()
            .x_label_formatter(&x_fmt)
            .y_label_formatter(&y_fmt)
            .max_light_lines(4)
            .x_desc(x_desc.as_str())
            .y_desc(y_desc.as_str())
            .label_style((FONT, LABEL_FONT_PX))
            .axis_desc_style((FONT, DESC_FONT_PX))
            .draw()
            .map_err(|e| fail(path, e))?;

        // Pixel cells of the plotting area, to drop points that land on the pixel of the
        // previous one (lossless at this resolution, and 60 000 samples draw fast).
        let cells = Cells {
            x0: x_range.0,
            sx: f64::from(pw.max(1)) / (x_range.1 - x_range.0),
            y0: y_range.0,
            sy: f64::from(ph.max(1)) / (y_range.1 - y_range.0),
        };
        for (k, (label, xs, ys)) in orbits.iter().enumerate() {
            let colour = series_colour(k);
            let runs: Vec<Vec<(f64, f64)>> = finite_runs(xs, ys)
                .into_iter()
                .map(|run| cells.dedupe(&run))
                .collect();
            draw_runs(&mut chart, &runs, colour, label, orbits.len() > 1)
                .map_err(|e| fail(path, format!("orbit \"{label}\": {e}")))?;
        }
        // The clearance last, over the traces: an orbit that reaches it must not hide
        // it (the legend names it).
        if let Some((c, circle)) = outline {
            let colour = rgb(REFERENCE_COLOUR);
            let top = circle.iter().map(|p| p.1).fold(f64::NEG_INFINITY, f64::max);
            let ann = chart
                .draw_series(std::iter::once(PathElement::new(
                    circle,
                    colour.stroke_width(CLEARANCE_WIDTH_PX),
                )))
                .map_err(|e| fail(path, e))?;
            if orbits.len() > 1 {
                ann.label(format!("clearance {}", fmt_with_unit(c, unit)))
                    .legend(move |(x, y)| {
                        PathElement::new(vec![(x, y), (x + 20, y)], colour.stroke_width(2))
                    });
            }
            chart
                .plotting_area()
                .draw(&Text::new(
                    "clearance",
                    (0.0, top),
                    (FONT, LABEL_FONT_PX)
                        .into_font()
                        .color(&NO_DATA_GREY)
                        .pos(Pos::new(HPos::Center, VPos::Bottom)),
                ))
                .map_err(|e| fail(path, e))?;
        }

        if !has_data {
            draw_no_data(&chart, x_range, y_range).map_err(|e| fail(path, e))?;
        }
        if orbits.len() > 1 {
            draw_legend(&mut chart).map_err(|e| fail(path, e))?;
        }
        Ok(())
    })
}

type Area<'b> = DrawingArea<BitMapBackend<'b>, Shift>;
type Chart<'c, 'b> =
    ChartContext<'c, BitMapBackend<'b>, Cartesian2d<RangedCoordf64, RangedCoordf64>>;

/// One stacked panel's chart: its caption, margins and label areas (room for the x
/// axis description on the last panel), over the given ranges.
fn panel_chart<'a, 'b>(
    area: &'a Area<'b>,
    title: &str,
    x_range: (f64, f64),
    y_range: (f64, f64),
    with_x_desc: bool,
) -> Result<Chart<'a, 'b>, String> {
    let x_label_area = if with_x_desc {
        X_LABEL_AREA_PX + TIME_AXIS_DESC_HEIGHT_PX
    } else {
        X_LABEL_AREA_PX
    };
    ChartBuilder::on(area)
        .caption(title, (FONT, CAPTION_FONT_PX))
        .margin_top(4)
        .margin_bottom(4)
        .margin_left(10)
        .margin_right(30)
        .x_label_area_size(x_label_area)
        .y_label_area_size(Y_LABEL_AREA_PX)
        .build_cartesian_2d(x_range.0..x_range.1, y_range.0..y_range.1)
        .map_err(|e| e.to_string())
}

/// Checks the path, draws into a bitmap of `width` × `height` and writes it; on an error
/// removes the half-drawn file that the backend writes when it is dropped.
fn render(
    path: &Path,
    width: u32,
    height: u32,
    draw: impl FnOnce(&Area<'_>) -> Result<(), PlotError>,
) -> Result<(), PlotError> {
    let is_png = path
        .extension()
        .and_then(|e| e.to_str())
        .is_some_and(|e| e.eq_ignore_ascii_case("png"));
    if !is_png {
        return Err(fail(
            path,
            "the file name must end in .png (a PNG is written)",
        ));
    }
    let result = {
        let root = BitMapBackend::new(path, (width, height)).into_drawing_area();
        root.fill(&WHITE)
            .map_err(|e| fail(path, e))
            .and_then(|()| draw(&root))
            .and_then(|()| {
                root.present()
                    .map_err(|e| fail(path, format!("writing: {e}")))
            })
    };
    if result.is_err() {
        let _ = std::fs::remove_file(path);
    }
    result
}

fn draw_title(area: &Area<'_>, title: &str) -> Result<(), String> {
    let (w, h) = area.dim_in_pixel();
    area.draw(&Text::new(
        title.to_owned(),
        ((w / 2) as i32, (h / 2) as i32),
        (FONT, TITLE_FONT_PX)
            .into_font()
            .color(&BLACK)
            .pos(Pos::new(HPos::Center, VPos::Center)),
    ))
    .map_err(|e| e.to_string())
}

fn draw_panel(
    area: &Area<'_>,
    panel: &Panel<'_>,
    t_range: (f64, f64),
    y_range: (f64, f64),
    marker: Option<f64>,
    x_desc: Option<&str>,
) -> Result<(), String> {
    let last = x_desc.is_some();
    let mut chart = panel_chart(area, panel.title, t_range, y_range, last)?;
    let x_fmt = |v: &f64| tick_label(*v, t_range.1 - t_range.0);
    let y_fmt = |v: &f64| tick_label(*v, y_range.1 - y_range.0);
    let mut mesh = chart.configure_mesh();
    mesh.y_desc(panel.y_label)
        .x_label_formatter(&x_fmt)
        .y_label_formatter(&y_fmt)
        .max_light_lines(4)
        .label_style((FONT, LABEL_FONT_PX))
        .axis_desc_style((FONT, DESC_FONT_PX));
    if let Some(d) = x_desc {
        mesh.x_desc(d);
    }
    mesh.draw().map_err(|e| e.to_string())?;

    if let Some(m) = marker {
        chart
            .draw_series(std::iter::once(PathElement::new(
                vec![(m, y_range.0), (m, y_range.1)],
                rgb(REFERENCE_COLOUR).stroke_width(1),
            )))
            .map_err(|e| e.to_string())?;
    }

    let mut has_data = false;
    let with_legend = panel.series.len() > 1;
    for (k, s) in panel.series.iter().enumerate() {
        let runs: Vec<Vec<(f64, f64)>> = finite_runs(s.t_s, s.v)
            .into_iter()
            .map(|run| decimate_min_max(&run, t_range))
            .collect();
        has_data |= !runs.is_empty();
        draw_runs(&mut chart, &runs, series_colour(k), s.label, with_legend)
            .map_err(|e| format!("series \"{}\": {e}", s.label))?;
    }
    if !has_data {
        draw_no_data(&chart, t_range, y_range)?;
    }
    if with_legend {
        draw_legend(&mut chart)?;
    }
    Ok(())
}

/// Draws each run as a line (a lone point as a dot), labelling the first drawing for the
/// legend; a series without a run still gets its legend entry.
fn draw_runs<'c, 'b: 'c>(
    chart: &mut Chart<'c, 'b>,
    runs: &[Vec<(f64, f64)>],
    colour: RGBColor,
    label: &str,
    with_legend: bool,
) -> Result<(), String> {
    let mut labelled = !with_legend;
    let legend = move |(x, y): (i32, i32)| {
        PathElement::new(vec![(x, y), (x + 20, y)], colour.stroke_width(2))
    };
    if runs.is_empty() && !labelled {
        chart
            .draw_series(LineSeries::new(std::iter::empty(), colour.stroke_width(1)))
            .map_err(|e| e.to_string())?
            .label(label)
            .legend(legend);
        return Ok(());
    }
    for run in runs {
        let ann = if run.len() == 1 {
            chart
                .draw_series(run.iter().map(|&p| Circle::new(p, 2, colour.filled())))
                .map_err(|e| e.to_string())?
        } else {
            chart
                .draw_series(LineSeries::new(run.iter().copied(), colour.stroke_width(1)))
                .map_err(|e| e.to_string())?
        };
        if !labelled {
            ann.label(label).legend(legend);
            labelled = true;
        }
    }
    Ok(())
}

fn draw_legend<'c, 'b: 'c>(chart: &mut Chart<'c, 'b>) -> Result<(), String> {
    chart
        .configure_series_labels()
        .position(SeriesLabelPosition::UpperRight)
        .background_style(WHITE.mix(0.9))
        .border_style(BLACK)
        .label_font((FONT, LABEL_FONT_PX))
        .draw()
        .map_err(|e| e.to_string())
}

fn draw_no_data(
    chart: &Chart<'_, '_>,
    x_range: (f64, f64),
    y_range: (f64, f64),
) -> Result<(), String> {
    chart
        .plotting_area()
        .draw(&Text::new(
            "no data",
            (0.5 * (x_range.0 + x_range.1), 0.5 * (y_range.0 + y_range.1)),
            (FONT, NO_DATA_FONT_PX)
                .into_font()
                .color(&NO_DATA_GREY)
                .pos(Pos::new(HPos::Center, VPos::Center)),
        ))
        .map_err(|e| e.to_string())
}

/// Smallest and largest of the finite values added.
#[derive(Default)]
struct Extent(Option<(f64, f64)>);

impl Extent {
    fn add(&mut self, v: f64) {
        if v.is_finite() {
            self.0 = Some(match self.0 {
                None => (v, v),
                Some((lo, hi)) => (lo.min(v), hi.max(v)),
            });
        }
    }

    fn get(&self) -> Option<(f64, f64)> {
        self.0
    }
}

/// Axis range of an extent: 5 % padding on each side; a constant gets ±1 around its
/// value (wider when ±1 is lost in the value's rounding); no value gets `empty`.
fn axis_range(extent: &Extent, empty: (f64, f64)) -> Result<(f64, f64), String> {
    let Some((lo, hi)) = extent.get() else {
        return Ok(empty);
    };
    let span = hi - lo;
    if !span.is_finite() {
        return Err(format!(
            "values from {lo:e} to {hi:e} span too much to plot"
        ));
    }
    let (a, b) = if span > 0.0 {
        (lo - 0.05 * span, hi + 0.05 * span)
    } else if lo - 1.0 < lo && hi + 1.0 > hi {
        (lo - 1.0, hi + 1.0)
    } else {
        (lo - 0.05 * lo.abs(), hi + 0.05 * hi.abs())
    };
    if a.is_finite() && b.is_finite() && a < b {
        Ok((a, b))
    } else if lo < hi {
        Ok((lo, hi))
    } else {
        Err(format!("values near {lo:e} are too large to plot"))
    }
}

/// Widens the shorter of two ranges (about its centre) so that a unit is as many pixels
/// along x (plotting width `pw`) as along y (height `ph`).
fn equal_scale(x: (f64, f64), y: (f64, f64), pw: u32, ph: u32) -> ((f64, f64), (f64, f64)) {
    let (pw, ph) = (f64::from(pw), f64::from(ph));
    let per_px = ((x.1 - x.0) / pw).max((y.1 - y.0) / ph);
    let (cx, cy) = (0.5 * (x.0 + x.1), 0.5 * (y.0 + y.1));
    let (hx, hy) = (0.5 * per_px * pw, 0.5 * per_px * ph);
    ((cx - hx, cx + hx), (cy - hy, cy + hy))
}

/// The runs of consecutive points where both coordinates are finite.
fn finite_runs(a: &[f64], b: &[f64]) -> Vec<Vec<(f64, f64)>> {
    let mut runs = Vec::new();
    let mut run = Vec::new();
    for (&x, &y) in a.iter().zip(b) {
        if x.is_finite() && y.is_finite() {
            run.push((x, y));
        } else if !run.is_empty() {
            runs.push(std::mem::take(&mut run));
        }
    }
    if !run.is_empty() {
        runs.push(run);
    }
    runs
}

/// A run of more than [`MAX_POINTS_PER_SERIES`] points reduced to the first, lowest,
/// highest and last point (in their order) of each of `MAX_POINTS_PER_SERIES / 4` equal
/// time buckets over `t_range`: the drawn envelope stays that of the full data.
fn decimate_min_max(run: &[(f64, f64)], t_range: (f64, f64)) -> Vec<(f64, f64)> {
    if run.len() <= MAX_POINTS_PER_SERIES {
        return run.to_vec();
    }
    let buckets = MAX_POINTS_PER_SERIES / 4;
    let scale = buckets as f64 / (t_range.1 - t_range.0);
    let last_bucket = (buckets - 1) as f64;
    let bucket = |t: f64| ((t - t_range.0) * scale).floor().clamp(0.0, last_bucket) as usize;
    let mut out = Vec::with_capacity(MAX_POINTS_PER_SERIES);
    let mut rest = run;
    while let Some(&(t_first, _)) = rest.first() {
        let b = bucket(t_first);
        let len = rest
            .iter()
            .position(|&(t, _)| bucket(t) != b)
            .unwrap_or(rest.len());
        let (chunk, tail) = rest.split_at(len);
        let (mut i_min, mut i_max) = (0, 0);
        for (i, &(_, v)) in chunk.iter().enumerate() {
            if v < chunk[i_min].1 {
                i_min = i;
            }
            if v > chunk[i_max].1 {
                i_max = i;
            }
        }
        let mut picks = [0, i_min, i_max, chunk.len() - 1];
        picks.sort_unstable();
        let mut previous = None;
        for i in picks {
            if previous != Some(i) {
                out.push(chunk[i]);
                previous = Some(i);
            }
        }
        rest = tail;
    }
    // Time running backwards would make more buckets than points: keep the data then.
    if out.len() >= run.len() {
        run.to_vec()
    } else {
        out
    }
}

/// Pixel cells of a plotting area, for dropping points that fall on the previous
/// point's pixel.
struct Cells {
    x0: f64,
    sx: f64,
    y0: f64,
    sy: f64,
}

impl Cells {
    fn cell(&self, (x, y): (f64, f64)) -> (i64, i64) {
        // `as` saturates, and the points are finite.
        (
            ((x - self.x0) * self.sx).floor() as i64,
            ((y - self.y0) * self.sy).floor() as i64,
        )
    }

    fn dedupe(&self, run: &[(f64, f64)]) -> Vec<(f64, f64)> {
        let mut out: Vec<(f64, f64)> = Vec::with_capacity(run.len().min(MAX_POINTS_PER_SERIES));
        let mut last_cell = None;
        for (i, &p) in run.iter().enumerate() {
            let c = self.cell(p);
            if last_cell != Some(c) || i + 1 == run.len() {
                out.push(p);
                last_cell = Some(c);
            }
        }
        out
    }
}

/// A tick value with as many decimals as an axis spanning `span` needs (its ticks are
/// 1, 2 or 5 × 10^k apart, at least span / 20), trailing zeros dropped, no "-0".
fn tick_label(v: f64, span: f64) -> String {
    // Very small or very large values (lifetime utilisation ~1e-10, L10h ~1e6 h) read
    // better in scientific notation than as a row of zeros.
    let mag = v.abs().max(span.abs());
    if mag != 0.0 && !(1e-3..1e6).contains(&mag) {
        let digits =
            ((mag / span.abs().max(f64::MIN_POSITIVE)).log10().ceil() as usize).clamp(1, 6);
        return if v == 0.0 {
            "0".into()
        } else {
            format!("{v:.digits$e}")
        };
    }
    let decimals = (2.0 - span.log10().floor()).clamp(0.0, 12.0) as usize;
    let mut s = format!("{v:.decimals$}");
    if s.contains('.') {
        s.truncate(s.trim_end_matches('0').trim_end_matches('.').len());
    }
    if s == "-0" {
        s.remove(0);
    }
    s
}

fn series_colour(k: usize) -> RGBColor {
    rgb(SERIES_COLOURS[k % SERIES_COLOURS.len()])
}

fn rgb((r, g, b): (u8, u8, u8)) -> RGBColor {
    RGBColor(r, g, b)
}

fn axis_desc(axis: &str, unit: &str) -> String {
    if unit.is_empty() {
        axis.to_owned()
    } else {
        format!("{axis} ({unit})")
    }
}

fn fmt_with_unit(v: f64, unit: &str) -> String {
    if unit.is_empty() {
        format!("{v}")
    } else {
        format!("{v} {unit}")
    }
}

/// A plot that could not be drawn: its file and what went wrong.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[error("plot {}: {what}", path.display())]
pub struct PlotError {
    pub path: std::path::PathBuf,
    pub what: String,
}

/// For callers whose own errors are still text.
impl From<PlotError> for String {
    fn from(e: PlotError) -> String {
        e.to_string()
    }
}

fn fail(path: &Path, what: impl Display) -> PlotError {
    PlotError {
        path: path.to_path_buf(),
        what: what.to_string(),
    }
}

/// How a [`BandPanel`]'s y axis is scaled.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum YScale {
    Linear,
    /// Logarithmic; non-positive values are left out.
    Log,
    /// Log when every finite value is positive and max/min > [`LOG_SPAN_RATIO`].
    Auto,
}

/// One distribution line: at each x the median, with the band from `lo` to `hi`
/// (p10–p90); all four slices the same length. A point with a non-finite x or median
/// breaks the line; a non-finite `lo`/`hi` leaves the band out there.
pub struct BandSeries<'a> {
    pub label: &'a str,
    pub x: &'a [f64],
    pub median: &'a [f64],
    pub lo: &'a [f64],
    pub hi: &'a [f64],
}

/// A panel of [`band_panels`].
pub struct BandPanel<'a> {
    pub title: &'a str,
    pub y_label: &'a str,
    pub series: Vec<BandSeries<'a>>,
    pub y_scale: YScale,
}

/// Whether a panel with these finite values is drawn on a log axis.
pub fn use_log(scale: YScale, values: impl Iterator<Item = f64>) -> bool {
    match scale {
        YScale::Linear => false,
        YScale::Log => true,
        YScale::Auto => {
            let mut e = Extent::default();
            let mut positive = true;
            for v in values.filter(|v| v.is_finite()) {
                positive &= v > 0.0;
                e.add(v);
            }
            positive && e.get().is_some_and(|(lo, hi)| hi > LOG_SPAN_RATIO * lo)
        }
    }
}

/// Stacked panels over a shared x axis (`x_label`), each series a median line with
/// markers at its points and its p10–p90 band filled in its colour at
/// [`BAND_OPACITY`] (drawn first, the lines over all bands); a log y axis where the
/// panel says or, with [`YScale::Auto`], where its values span more than
/// [`LOG_SPAN_RATIO`]. Sizes as [`time_panels`]. Errors as [`x_panels`].
pub fn band_panels(
    path: &Path,
    title: &str,
    x_label: &str,
    panels: &[BandPanel<'_>],
) -> Result<(), PlotError> {
    if panels.len() > MAX_PANELS {
        return Err(fail(
            path,
            format!("{} panels, at most {MAX_PANELS} fit one plot", panels.len()),
        ));
    }
    let mut x_extent = Extent::default();
    let mut layout = Vec::with_capacity(panels.len());
    for (i, panel) in panels.iter().enumerate() {
        for s in &panel.series {
            let n = s.x.len();
            if s.median.len() != n || s.lo.len() != n || s.hi.len() != n {
                return Err(fail(
                    path,
                    format!(
                        "panel {} \"{}\", series \"{}\": {} x, {} medians, {} lo, {} hi",
                        i + 1,
                        panel.title,
                        s.label,
                        n,
                        s.median.len(),
                        s.lo.len(),
                        s.hi.len()
                    ),
                ));
            }
        }
        let all = || {
            panel.series.iter().flat_map(|s| {
                s.x.iter()
                    .zip(s.median.iter().zip(s.lo.iter().zip(s.hi)))
                    .filter(|(x, _)| x.is_finite())
                    .flat_map(|(_, (m, (l, h)))| [*m, *l, *h])
            })
        };
        let log = use_log(panel.y_scale, all());
        let mut y = Extent::default();
        for v in all() {
            if !log || v > 0.0 {
                y.add(if log { v.log10() } else { v });
            }
        }
        for s in &panel.series {
            for (&x, &m) in s.x.iter().zip(s.median) {
                if m.is_finite() {
                    x_extent.add(x);
                }
            }
        }
        let r = axis_range(&y, (-1.0, 1.0))
            .map_err(|e| fail(path, format!("panel \"{}\": {e}", panel.title)))?;
        layout.push((log, r));
    }
    let x_range = axis_range(&x_extent, (0.0, 1.0)).map_err(|e| fail(path, format!("x {e}")))?;
    let height = time_panels_height_px(panels.len());
    render(path, TIME_WIDTH_PX, height, |root| {
        let (title_area, body) = root.split_vertically(TITLE_HEIGHT_PX);
        draw_title(&title_area, title).map_err(|e| fail(path, e))?;
        let n = panels.len().max(1);
        let breaks: Vec<u32> = (1..n).map(|i| PANEL_HEIGHT_PX * i as u32).collect();
        let areas = body.split_by_breakpoints::<u32, u32, _, _>([], breaks);
        for (i, ((panel, area), (log, y_range))) in
            panels.iter().zip(&areas).zip(&layout).enumerate()
        {
            let last = (i + 1 == n).then_some(x_label);
            draw_band_panel(area, panel, x_range, *y_range, *log, last)
                .map_err(|e| fail(path, format!("panel \"{}\": {e}", panel.title)))?;
        }
        Ok(())
    })
}

/// A log axis is drawn as log10 of the values on a linear axis, its ticks labelled
/// with the values themselves.
fn draw_band_panel(
    area: &Area<'_>,
    panel: &BandPanel<'_>,
    x_range: (f64, f64),
    y_range: (f64, f64),
    log: bool,
    x_desc: Option<&str>,
) -> Result<(), String> {
    let y_label = if log {
        format!("{} (log)", panel.y_label)
    } else {
        panel.y_label.to_string()
    };
    let mut chart = panel_chart(area, panel.title, x_range, y_range, x_desc.is_some())?;
    let x_fmt = |v: &f64| tick_label(*v, x_range.1 - x_range.0);
    let y_fmt = |v: &f64| {
        if log {
            let x = 10f64.powf(*v);
            tick_label(x, x)
        } else {
            tick_label(*v, y_range.1 - y_range.0)
        }
    };
    let mut mesh = chart.configure_mesh();
    mesh.y_desc(y_label.as_str())
        .x_label_formatter(&x_fmt)
        .y_label_formatter(&y_fmt)
        .max_light_lines(4)
        .label_style((FONT, LABEL_FONT_PX))
        .axis_desc_style((FONT, DESC_FONT_PX));
    if let Some(d) = x_desc {
        mesh.x_desc(d);
    }
    mesh.draw().map_err(|e| e.to_string())?;
    let tf = |v: f64| {
        if !log {
            v
        } else if v > 0.0 {
            v.log10()
        } else {
            f64::NAN
        }
    };
    // Bands first, each run of points with a finite band one polygon.
    for (k, s) in panel.series.iter().enumerate() {
        let fill = series_colour(k).mix(BAND_OPACITY).filled();
        let pts: Vec<(f64, f64, f64)> =
            s.x.iter()
                .zip(s.lo.iter().zip(s.hi))
                .map(|(&x, (&l, &h))| (x, tf(l), tf(h)))
                .collect();
        let mut run: Vec<(f64, f64, f64)> = Vec::new();
        let mut flush = |run: &mut Vec<(f64, f64, f64)>| -> Result<(), String> {
            if run.len() >= 2 {
                let poly: Vec<(f64, f64)> = run
                    .iter()
                    .map(|p| (p.0, p.2))
                    .chain(run.iter().rev().map(|p| (p.0, p.1)))
                    .collect();
                chart
                    .draw_series(std::iter::once(Polygon::new(poly, fill)))
                    .map_err(|e| e.to_string())?;
            }
            run.clear();
            Ok(())
        };
        for p in pts {
            if p.0.is_finite() && p.1.is_finite() && p.2.is_finite() {
                run.push(p);
            } else {
                flush(&mut run)?;
            }
        }
        flush(&mut run)?;
    }
    let mut has_data = false;
    let with_legend = panel.series.len() > 1;
    for (k, s) in panel.series.iter().enumerate() {
        let colour = series_colour(k);
        let med: Vec<f64> = s.median.iter().map(|&v| tf(v)).collect();
        let runs = finite_runs(s.x, &med);
        has_data |= !runs.is_empty();
        draw_runs(&mut chart, &runs, colour, s.label, with_legend)
            .map_err(|e| format!("series \"{}\": {e}", s.label))?;
        chart
            .draw_series(
                runs.iter()
                    .flatten()
                    .map(|&p| Circle::new(p, MARKER_RADIUS_PX, colour.filled())),
            )
            .map_err(|e| format!("series \"{}\": {e}", s.label))?;
    }
    if !has_data {
        draw_no_data(&chart, x_range, y_range)?;
    }
    if with_legend {
        draw_legend(&mut chart)?;
    }
    Ok(())
}

/// One line of a [`frequency_panels`] plot: `x_hz[i]`, `v[i]`; non-finite points are
/// skipped. `markers`: a dot at every point (measured lines) besides the line.
pub struct FreqSeries<'a> {
    pub label: &'a str,
    pub x_hz: &'a [f64],
    pub v: &'a [f64],
    pub markers: bool,
}

/// One panel of a [`frequency_panels`] plot; `y_range` fixes the y axis (coherence
/// 0..1), `None` takes it from the data.
pub struct FreqPanel<'a> {
    pub title: &'a str,
    pub y_label: &'a str,
    pub y_range: Option<(f64, f64)>,
    pub series: Vec<FreqSeries<'a>>,
    /// Horizontal reference lines (value, label): the ISO 14839-3 zone limits.
    pub references: Vec<(f64, &'a str)>,
}

/// Stacked panels over a shared logarithmic frequency axis from `x_range_hz.0` to
/// `x_range_hz.1`: a sensitivity function's magnitude, phase and coherence.
pub fn frequency_panels(
    path: &Path,
    title: &str,
    x_range_hz: (f64, f64),
    panels: &[FreqPanel<'_>],
) -> Result<(), PlotError> {
    let (lo, hi) = x_range_hz;
    if !(lo.is_finite() && hi.is_finite() && lo > 0.0 && lo < hi) {
        return Err(fail(path, format!("frequency range {lo}..{hi} Hz")));
    }
    if panels.is_empty() || panels.len() > MAX_PANELS {
        return Err(fail(path, format!("{} panels", panels.len())));
    }
    for (i, panel) in panels.iter().enumerate() {
        for s in &panel.series {
            if s.x_hz.len() != s.v.len() {
                return Err(fail(
                    path,
                    format!(
                        "panel {i} ({}), series {}: {} frequencies but {} values",
                        panel.title,
                        s.label,
                        s.x_hz.len(),
                        s.v.len()
                    ),
                ));
            }
        }
    }
    let height = time_panels_height_px(panels.len());
    render(path, TIME_WIDTH_PX, height, |root| {
        let (top, rest) = root.split_vertically(TITLE_HEIGHT_PX);
        draw_title(&top, title).map_err(|e| fail(path, e))?;
        let areas = rest.split_evenly((panels.len(), 1));
        for (k, (panel, area)) in panels.iter().zip(areas.iter()).enumerate() {
            let last = k + 1 == panels.len();
            draw_freq_panel(area, panel, (lo, hi), last).map_err(|e| fail(path, e))?;
        }
        Ok(())
    })
}

fn draw_freq_panel(
    area: &Area<'_>,
    panel: &FreqPanel<'_>,
    (lo, hi): (f64, f64),
    last: bool,
) -> Result<(), String> {
    let finite: Vec<f64> = panel
        .series
        .iter()
        .flat_map(|s| {
            s.x_hz
                .iter()
                .zip(s.v)
                .filter(|(x, v)| x.is_finite() && v.is_finite() && **x >= lo && **x <= hi)
                .map(|(_, v)| *v)
        })
        .chain(panel.references.iter().map(|r| r.0))
        .collect();
    let (y0, y1) = match panel.y_range {
        Some(r) => r,
        None if finite.is_empty() => (-1.0, 1.0),
        None => {
            let a = finite.iter().copied().fold(f64::INFINITY, f64::min);
            let b = finite.iter().copied().fold(f64::NEG_INFINITY, f64::max);
            let pad = ((b - a) * 0.05).max(1e-9);
            (a - pad, b + pad)
        }
    };
    let x_label_area = if last {
        X_LABEL_AREA_PX + TIME_AXIS_DESC_HEIGHT_PX
    } else {
        X_LABEL_AREA_PX
    };
    let mut chart = ChartBuilder::on(area)
        .caption(panel.title, (FONT, CAPTION_FONT_PX))
        .margin_top(4)
        .margin_bottom(4)
        .margin_left(10)
        .margin_right(30)
        .x_label_area_size(x_label_area)
        .y_label_area_size(Y_LABEL_AREA_PX)
        .build_cartesian_2d((lo..hi).log_scale(), y0..y1)
        .map_err(|e| e.to_string())?;
    let y_fmt = |v: &f64| tick_label(*v, y1 - y0);
    let x_fmt = |v: &f64| format!("{v:.0}");
    let mut mesh = chart.configure_mesh();
    mesh.y_desc(panel.y_label)
        .x_label_formatter(&x_fmt)
        .y_label_formatter(&y_fmt)
        .max_light_lines(4)
        .label_style((FONT, LABEL_FONT_PX))
        .axis_desc_style((FONT, DESC_FONT_PX));
    if last {
        mesh.x_desc("f (Hz)");
    }
    mesh.draw().map_err(|e| e.to_string())?;
    for (v, label) in &panel.references {
        chart
            .draw_series(std::iter::once(PathElement::new(
                vec![(lo, *v), (hi, *v)],
                rgb(REFERENCE_COLOUR).stroke_width(1),
            )))
            .map_err(|e| e.to_string())?;
        chart
            .draw_series(std::iter::once(Text::new(
                label.to_string(),
                (lo * 1.05, *v),
                (FONT, LABEL_FONT_PX)
                    .into_font()
                    .color(&rgb(REFERENCE_COLOUR)),
            )))
            .map_err(|e| e.to_string())?;
    }
    for (k, s) in panel.series.iter().enumerate() {
        let colour = rgb(SERIES_COLOURS[k % SERIES_COLOURS.len()]);
        let pts: Vec<(f64, f64)> = s
            .x_hz
            .iter()
            .zip(s.v)
            .filter(|(x, v)| x.is_finite() && v.is_finite() && **x >= lo && **x <= hi)
            .map(|(x, v)| (*x, v.clamp(y0, y1)))
            .collect();
        chart
            .draw_series(LineSeries::new(pts.iter().copied(), colour.stroke_width(2)))
            .map_err(|e| e.to_string())?
            .label(s.label)
            .legend(move |(x, y)| {
                PathElement::new(vec![(x, y), (x + 20, y)], colour.stroke_width(2))
            });
        if s.markers {
            chart
                .draw_series(
                    pts.iter()
                        .map(|p| Circle::new(*p, MARKER_RADIUS_PX, colour.filled())),
                )
                .map_err(|e| e.to_string())?;
        }
    }
    if panel.series.len() > 1 {
        chart
            .configure_series_labels()
            .background_style(WHITE.mix(0.8))
            .border_style(BLACK)
            .label_font((FONT, LABEL_FONT_PX))
            .draw()
            .map_err(|e| e.to_string())?;
    }
    Ok(())
}
