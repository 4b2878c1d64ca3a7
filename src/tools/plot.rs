//! The plots of a run (SVG, plotters), written by `iziman run` into `DIR/plots/` and by
//! `iziman plot DIR`:
//! - `joint_angles.svg`: hip, knee and ankle pitch of both legs over one gait cycle in percent
//!   (the paper's Fig. 6b), with an optional reference band behind the curves;
//! - `com_path.svg`: the COM projection over the footprints, top view (Figs. 5, 6c/d);
//! - `stick_figures.svg`: one side-view panel per step, the walker at five instants of it (Figs. 4–5);
//! - `com_time.svg`: the COM's x, y and z against time, with the ZMP (Fig. 6c/d);
//! - `convergence.svg`: the search's fitness against exchange round for a few frames.
//!
//! `iziman plot DIR --png` renders each to PNG as well (resvg, twice the SVG's size).
//!
//! The reference file (`--reference FILE`) is CSV with the header `percent,joint,mean,sd`
//! ([`crate::model::normative`] gives the format); the band drawn is mean ± sd.
//! `--reference builtin` is the normative data shipped in
//! `data/normative/` (Schwartz et al. 2008, free speed; its README says what it is).

use std::path::Path;

use plotters::prelude::*;

use crate::rundir::{ANKLE, HEEL, HIP, KNEE, L, R, Row, TOE, read_trajectory};
use crate::tools::inspect::read_traces_saying;

/// Why plots could not be made.
#[derive(Debug, thiserror::Error)]
pub enum PlotError {
    /// The run directory could not be read.
    #[error(transparent)]
    Read(#[from] crate::rundir::ReadError),
    /// The reference file is unreadable or malformed.
    #[error("reference {path}: {message}")]
    Reference {
        /// The file.
        path: String,
        /// What is wrong.
        message: String,
    },
    /// Drawing or writing failed.
    #[error("plot {name}: {message}")]
    Draw {
        /// The plot.
        name: String,
        /// Why.
        message: String,
    },
}

pub use crate::model::normative::RefPoint;

/// Reference bands for hip, knee and ankle.
pub type Reference = crate::model::normative::Bands;

/// The normative data shipped with iziman (`--reference builtin`).
pub const BUILTIN_REFERENCE: &str = crate::model::normative::BUILTIN;

/// Reads a reference file (format in the module doc), or the built-in one for `builtin`.
pub fn read_reference(path: &Path) -> Result<Reference, PlotError> {
    if path == Path::new("builtin") {
        return parse_reference(BUILTIN_REFERENCE, path);
    }
    let text = crate::config::read_small(path, 16 << 20, "normative gait data is a CSV file of a few kilobytes")
        .map_err(|e| PlotError::Reference { path: path.display().to_string(), message: e.to_string() })?;
    parse_reference(&text, path)
}

/// Parses reference text (`path` names it in errors).
pub fn parse_reference(text: &str, path: &Path) -> Result<Reference, PlotError> {
    crate::model::normative::parse(text)
        .map(|n| n.bands)
        .map_err(|message| PlotError::Reference { path: path.display().to_string(), message })
}

fn draw_err(name: &str) -> impl Fn(&dyn std::fmt::Display) -> PlotError + '_ {
    move |e| PlotError::Draw { name: name.into(), message: e.to_string() }
}

/// Frames of the left foot's footfalls (end of a single support on the right).
fn left_footfalls(rows: &[Row]) -> Vec<usize> {
    (1..rows.len()).filter(|&i| rows[i - 1].support == "right" && rows[i].support == "both").collect()
}

const LEFT: RGBColor = RGBColor(31, 119, 180);
const RIGHT: RGBColor = RGBColor(214, 39, 40);
const BAND: RGBColor = RGBColor(160, 160, 160);
const GRID: RGBColor = RGBColor(225, 225, 225);
const ZMP: RGBColor = RGBColor(255, 140, 0);

/// A tick label: the shortest text that reads back to the value (`20`, `0.25`, `-0.1`), never
/// `20.0` or `-0`.
fn tick(v: &f64) -> String {
    let r = (v * 1e9).round() / 1e9;
    if r == 0.0 { "0".into() } else { format!("{r}") }
}

/// The mesh every chart shares: major grid lines only, light; short tick labels.
fn mesh<DB: DrawingBackend>(
    chart: &mut ChartContext<
        '_,
        DB,
        Cartesian2d<plotters::coord::types::RangedCoordf64, plotters::coord::types::RangedCoordf64>,
    >,
    x_desc: &str,
    y_desc: &str,
    x_labels: usize,
) -> Result<(), DrawingAreaErrorKind<DB::ErrorType>> {
    // plotters looks for tick points without end on an axis that is not a finite span (no
    // values, or values so far apart that their difference overflows): refused instead.
    // `plot_run` refuses such rows first, naming them; this keeps any other way in from hanging.
    let finite = |r: std::ops::Range<f64>| (r.end - r.start).is_finite();
    if !finite(chart.x_range()) || !finite(chart.y_range()) {
        return Err(DrawingAreaErrorKind::LayoutError);
    }
    chart
        .configure_mesh()
        .x_labels(x_labels)
        .x_desc(x_desc)
        .y_desc(y_desc)
        .bold_line_style(GRID)
        .light_line_style(TRANSPARENT)
        .x_label_formatter(&tick)
        .y_label_formatter(&tick)
        .label_style(("sans-serif", 13))
        .axis_desc_style(("sans-serif", 14))
        .draw()
}

/// What a key entry shows.
#[derive(Clone, Copy)]
enum Swatch {
    Line(RGBColor),
    Dashed(RGBColor),
    Patch(RGBColor),
}

/// A key in a strip of its own (above the charts), so that it never covers a curve.
fn key<DB: DrawingBackend>(
    area: &DrawingArea<DB, plotters::coord::Shift>,
    items: &[(&str, Swatch)],
) -> Result<(), DrawingAreaErrorKind<DB::ErrorType>> {
    let style = ("sans-serif", 14).into_font().color(&BLACK);
    let widths: Vec<i32> = items.iter().map(|(t, _)| 34 + 8 * t.chars().count() as i32 + 20).collect();
    let total: i32 = widths.iter().sum();
    let (w, h) = area.dim_in_pixel();
    let mut x = ((w as i32 - total) / 2).max(4);
    let y = h as i32 / 2;
    for ((text, swatch), width) in items.iter().zip(widths) {
        match *swatch {
            Swatch::Line(c) => area.draw(&PathElement::new(vec![(x, y), (x + 26, y)], c.stroke_width(3)))?,
            Swatch::Dashed(c) => {
                for k in 0..3 {
                    area.draw(&PathElement::new(vec![(x + 10 * k, y), (x + 10 * k + 6, y)], c.stroke_width(2)))?;
                }
            }
            Swatch::Patch(c) => area.draw(&Rectangle::new([(x, y - 6), (x + 26, y + 6)], c.mix(0.35).filled()))?,
        }
        area.draw(&Text::new(text.to_string(), (x + 34, y - 8), style.clone()))?;
        x += width;
    }
    Ok(())
}

fn joint_angles(rows: &[Row], reference: Option<&Reference>, svg: &mut String) -> Result<(), PlotError> {
    let name = "joint_angles";
    let e = draw_err(name);
    // Each leg's mean stride from its own heel strikes (GAIT.md "human-likeness"), when the walk
    // has full cycles of both; else one stride of the left leg with the right leg beside it.
    let strides = crate::tools::human::mean_stride(rows, L).zip(crate::tools::human::mean_stride(rows, R));
    let falls = left_footfalls(rows);
    let (a, b) =
        if falls.len() >= 3 { (falls[falls.len() / 2 - 1], falls[falls.len() / 2]) } else { (0, rows.len() - 1) };
    let span = (b - a).max(1) as f64;
    let title = match &strides {
        Some((l, r)) => format!(
            "Mean stride of each leg, from its own heel strike ({} left and {} right cycles)",
            l.cycles, r.cycles
        ),
        None => "Joint angles over one gait cycle (left heel strike to left heel strike)".to_string(),
    };
    let root = SVGBackend::with_string(svg, (900, 940)).into_drawing_area();
    root.fill(&WHITE).map_err(|x| e(&x))?;
    let root = root.titled(&title, ("sans-serif", 20)).map_err(|x| e(&x))?;
    let (strip, body) = root.split_vertically(34);
    let mut items = vec![("left leg", Swatch::Line(LEFT)), ("right leg", Swatch::Line(RIGHT))];
    if reference.is_some() {
        items.push(("reference (mean ± sd)", Swatch::Patch(BAND)));
    }
    key(&strip, &items).map_err(|x| e(&x))?;
    for (k, (area, (joint, col))) in
        body.split_evenly((3, 1)).iter().zip([("hip", 0usize), ("knee", 2), ("ankle", 3)]).enumerate()
    {
        let series = |off: usize| {
            rows[a..=b]
                .iter()
                .enumerate()
                .map(move |(i, r)| (100.0 * i as f64 / span, r.angles[off + col]))
                .collect::<Vec<_>>()
        };
        let mean = |s: &crate::tools::human::Stride| {
            s.angles[k].iter().enumerate().map(|(p, v)| (p as f64, *v)).collect::<Vec<_>>()
        };
        let (ls, rs) = match &strides {
            Some((l, r)) => (mean(l), mean(r)),
            None => (series(0), series(5)),
        };
        let band = reference.map(|r| r[k].clone()).unwrap_or_default();
        let vals = ls.iter().chain(&rs).map(|p| p.1).chain(band.iter().flat_map(|p| [p.mean - p.sd, p.mean + p.sd]));
        let (lo, hi) = vals.fold((f64::INFINITY, f64::NEG_INFINITY), |(lo, hi), v| (lo.min(v), hi.max(v)));
        let pad = ((hi - lo) * 0.1).max(1.0);
        let mut chart = ChartBuilder::on(area)
            .caption(format!("{joint} pitch"), ("sans-serif", 16))
            .margin(8)
            .margin_right(24)
            .x_label_area_size(38)
            .y_label_area_size(55)
            .build_cartesian_2d(0f64..100f64, (lo - pad)..(hi + pad))
            .map_err(|x| e(&x))?;
        mesh(&mut chart, "gait cycle (%)", "angle (°)", 11).map_err(|x| e(&x))?;
        if !band.is_empty() {
            let mut poly: Vec<(f64, f64)> = band.iter().map(|p| (p.percent, p.mean + p.sd)).collect();
            poly.extend(band.iter().rev().map(|p| (p.percent, p.mean - p.sd)));
            chart
                .draw_series(std::iter::once(Polygon::new(poly, BAND.mix(0.35).filled())))
                .map_err(|x| e(&x))?
                .label("reference (mean ± sd)");
        }
        chart.draw_series(LineSeries::new(ls, LEFT.stroke_width(2))).map_err(|x| e(&x))?.label("left");
        chart.draw_series(LineSeries::new(rs, RIGHT.stroke_width(2))).map_err(|x| e(&x))?.label("right");
    }
    root.present().map_err(|x| e(&x))
}

fn sole(r: &Row, leg: usize, breadth: f64) -> Vec<(f64, f64)> {
    let (h, t) = (r.p[leg + HEEL], r.p[leg + TOE]);
    let d = (t - h).xy();
    let n = if d.norm() > 0.0 {
        nalgebra::Vector2::new(-d.y, d.x) / d.norm() * 0.5 * breadth
    } else {
        nalgebra::Vector2::new(0.0, 0.5 * breadth)
    };
    vec![
        (h.x - n.x, h.y - n.y),
        (t.x - n.x, t.y - n.y),
        (t.x + n.x, t.y + n.y),
        (h.x + n.x, h.y + n.y),
        (h.x - n.x, h.y - n.y),
    ]
}

fn com_path(rows: &[Row], foot_breadth: f64, svg: &mut String) -> Result<(), PlotError> {
    let name = "com_path";
    let e = draw_err(name);
    // Every distinct planted position of each foot.
    let mut prints: Vec<(usize, Vec<(f64, f64)>)> = Vec::new();
    for r in rows {
        for (leg, label) in [(L, "left"), (R, "right")] {
            if r.support == "both" || r.support == label {
                let s = sole(r, leg, foot_breadth);
                if !prints
                    .iter()
                    .any(|(l, p)| *l == leg && (p[0].0 - s[0].0).abs() < 1e-9 && (p[0].1 - s[0].1).abs() < 1e-9)
                {
                    prints.push((leg, s));
                }
            }
        }
    }
    let zmp: Vec<(f64, f64)> = rows.iter().filter_map(|r| r.zmp.map(|z| (z[0], z[1]))).collect();
    let xs = prints.iter().flat_map(|(_, p)| p.iter().map(|q| q.0)).chain(rows.iter().map(|r| r.com.x));
    let ys = prints.iter().flat_map(|(_, p)| p.iter().map(|q| q.1)).chain(rows.iter().map(|r| r.com.y));
    let (x0, x1) = xs.fold((f64::INFINITY, f64::NEG_INFINITY), |(a, b), v| (a.min(v), b.max(v)));
    let (y0, y1) = ys.fold((f64::INFINITY, f64::NEG_INFINITY), |(a, b), v| (a.min(v), b.max(v)));
    let (padx, pady) = ((x1 - x0) * 0.03, (y1 - y0) * 0.15);
    let width = 1100u32;
    // Equal scales on both axes: the footprints keep their shape.
    let height =
        ((width as f64 - 110.0) * (y1 - y0 + 2.0 * pady) / (x1 - x0 + 2.0 * padx) + 150.0).clamp(260.0, 900.0) as u32;
    let root = SVGBackend::with_string(svg, (width, height)).into_drawing_area();
    root.fill(&WHITE).map_err(|x| e(&x))?;
    let root = root.titled("COM projection over the footprints (top view)", ("sans-serif", 20)).map_err(|x| e(&x))?;
    let (strip, body) = root.split_vertically(30);
    let mut items = vec![
        ("left sole", Swatch::Patch(LEFT)),
        ("right sole", Swatch::Patch(RIGHT)),
        ("COM projection", Swatch::Line(BLACK)),
    ];
    if !zmp.is_empty() {
        items.push(("ZMP", Swatch::Dashed(ZMP)));
    }
    key(&strip, &items).map_err(|x| e(&x))?;
    let mut chart = ChartBuilder::on(&body)
        .margin(10)
        .margin_right(24)
        .x_label_area_size(40)
        .y_label_area_size(60)
        .build_cartesian_2d((x0 - padx)..(x1 + padx), (y0 - pady)..(y1 + pady))
        .map_err(|x| e(&x))?;
    mesh(&mut chart, "x, forward (m)", "y, left (m)", 10).map_err(|x| e(&x))?;
    for (leg, label, col) in [(L, "left sole", LEFT), (R, "right sole", RIGHT)] {
        let polys: Vec<_> = prints
            .iter()
            .filter(|(l, _)| *l == leg)
            .map(|(_, p)| Polygon::new(p.clone(), col.mix(0.25).filled()))
            .collect();
        chart.draw_series(polys).map_err(|x| e(&x))?.label(label);
    }
    if !zmp.is_empty() {
        chart.draw_series(DashedLineSeries::new(zmp, 4, 3, ZMP.stroke_width(1))).map_err(|x| e(&x))?.label("ZMP");
    }
    chart
        .draw_series(LineSeries::new(rows.iter().map(|r| (r.com.x, r.com.y)), BLACK.stroke_width(2)))
        .map_err(|x| e(&x))?
        .label("COM projection");
    root.present().map_err(|x| e(&x))
}

/// The frames of each step: from the end of the previous swing (or the start) to the end of
/// this step's swing (its single support).
fn step_frames(rows: &[Row]) -> Vec<std::ops::Range<usize>> {
    let mut out = Vec::new();
    let mut start = 0;
    for i in 1..=rows.len() {
        let ends = i == rows.len() || (rows[i - 1].phase == "single" && rows[i].phase != "single");
        if ends && rows[start..i].iter().any(|r| r.phase == "single") {
            out.push(start..i);
            start = i;
        }
    }
    out
}

/// One panel per step (the paper's Fig. 4–5): the walker at a few instants of that step, side view.
fn stick_figures(rows: &[Row], svg: &mut String) -> Result<(), PlotError> {
    let name = "stick_figures";
    let e = draw_err(name);
    let steps = step_frames(rows);
    let steps = if steps.is_empty() { std::iter::once(0..rows.len()).collect() } else { steps };
    let cols = steps.len().min(5);
    let lines = steps.len().div_ceil(cols);
    let z1 = rows.iter().map(|r| r.p[1].z).fold(0.0, f64::max);
    // Every panel spans the widest step's forward extent, at one scale.
    let extent = |r: &std::ops::Range<usize>| {
        rows[r.clone()]
            .iter()
            .flat_map(|q| q.p.iter().map(|p| p.x))
            .fold((f64::INFINITY, f64::NEG_INFINITY), |(a, b), v| (a.min(v), b.max(v)))
    };
    let widest = steps.iter().map(|r| extent(r).1 - extent(r).0).fold(0.0, f64::max);
    let pad = 0.06 * z1;
    let panel_h = 330u32;
    let panel_w = ((panel_h as f64 - 70.0) * (widest + 2.0 * pad) / (z1 + 2.0 * pad) + 70.0).clamp(200.0, 600.0) as u32;
    let root = SVGBackend::with_string(svg, (panel_w * cols as u32, panel_h * lines as u32 + 70)).into_drawing_area();
    root.fill(&WHITE).map_err(|x| e(&x))?;
    let root = root.titled("Side view, one panel per step (darker: later)", ("sans-serif", 20)).map_err(|x| e(&x))?;
    let (strip, body) = root.split_vertically(30);
    key(
        &strip,
        &[("left leg", Swatch::Line(LEFT)), ("right leg", Swatch::Line(RIGHT)), ("trunk", Swatch::Line(BLACK))],
    )
    .map_err(|x| e(&x))?;
    for (k, (area, range)) in body.split_evenly((lines, cols)).iter().zip(&steps).enumerate() {
        let (x0, x1) = extent(range);
        let mid = 0.5 * (x0 + x1);
        let mut chart = ChartBuilder::on(area)
            .caption(format!("step {}", k + 1), ("sans-serif", 15))
            .margin(6)
            .margin_right(14)
            .x_label_area_size(32)
            .y_label_area_size(45)
            .build_cartesian_2d((mid - 0.5 * widest - pad)..(mid + 0.5 * widest + pad), (-pad)..(z1 + pad))
            .map_err(|x| e(&x))?;
        let (xd, yd) = if k == 0 { ("x (m)", "z (m)") } else { ("", "") };
        mesh(&mut chart, xd, yd, 4).map_err(|x| e(&x))?;
        chart
            .draw_series(LineSeries::new([(mid - widest, 0.0), (mid + widest, 0.0)], BLACK.mix(0.6)))
            .map_err(|x| e(&x))?;
        // Five instants from the step's first frame to its last.
        let n = range.len();
        let picks: Vec<usize> = (0..5).map(|i| range.start + i * (n - 1) / 4).collect();
        for (i, &f) in picks.iter().enumerate() {
            let r = &rows[f];
            let fade = 0.25 + 0.75 * i as f64 / 4.0;
            for (leg, col) in [(L, LEFT), (R, RIGHT)] {
                let pts = [HIP, KNEE, ANKLE, HEEL, TOE, ANKLE].iter().map(|j| (r.p[leg + j].x, r.p[leg + j].z));
                chart
                    .draw_series(std::iter::once(PathElement::new(
                        pts.collect::<Vec<_>>(),
                        col.mix(fade).stroke_width(2),
                    )))
                    .map_err(|x| e(&x))?;
            }
            let trunk = vec![(r.p[0].x, r.p[0].z), (r.p[1].x, r.p[1].z)];
            chart
                .draw_series(std::iter::once(PathElement::new(trunk, BLACK.mix(fade).stroke_width(2))))
                .map_err(|x| e(&x))?;
        }
    }
    root.present().map_err(|x| e(&x))
}

/// The COM against time (the paper's Fig. 6c/d): forward, lateral and vertical, each with the
/// ZMP where the run has it.
fn com_time(rows: &[Row], svg: &mut String) -> Result<(), PlotError> {
    let name = "com_time";
    let e = draw_err(name);
    let root = SVGBackend::with_string(svg, (900, 820)).into_drawing_area();
    root.fill(&WHITE).map_err(|x| e(&x))?;
    let root = root.titled("Centre of mass against time", ("sans-serif", 20)).map_err(|x| e(&x))?;
    let (strip, body) = root.split_vertically(30);
    let has_zmp = rows.iter().any(|r| r.zmp.is_some());
    let mut items = vec![("COM", Swatch::Line(BLACK))];
    if has_zmp {
        items.push(("ZMP", Swatch::Dashed(ZMP)));
    }
    key(&strip, &items).map_err(|x| e(&x))?;
    let t1 = rows.last().map_or(1.0, |r| r.t).max(1e-6);
    for (k, area) in body.split_evenly((3, 1)).iter().enumerate() {
        let com: Vec<(f64, f64)> = rows.iter().map(|r| (r.t, [r.com.x, r.com.y, r.com.z][k])).collect();
        let zmp: Vec<(f64, f64)> =
            if k < 2 { rows.iter().filter_map(|r| r.zmp.map(|z| (r.t, z[k]))).collect() } else { Vec::new() };
        let (lo, hi) = com
            .iter()
            .chain(&zmp)
            .map(|p| p.1)
            .fold((f64::INFINITY, f64::NEG_INFINITY), |(a, b), v| (a.min(v), b.max(v)));
        let pad = ((hi - lo) * 0.08).max(1e-3);
        let desc = ["x, forward (m)", "y, left (m)", "z, up (m)"][k];
        let mut chart = ChartBuilder::on(area)
            .margin(8)
            .margin_right(24)
            .x_label_area_size(36)
            .y_label_area_size(60)
            .build_cartesian_2d(0f64..t1, (lo - pad)..(hi + pad))
            .map_err(|x| e(&x))?;
        mesh(&mut chart, if k == 2 { "time (s)" } else { "" }, desc, 10).map_err(|x| e(&x))?;
        if !zmp.is_empty() {
            chart.draw_series(DashedLineSeries::new(zmp, 4, 3, ZMP.stroke_width(1))).map_err(|x| e(&x))?;
        }
        chart.draw_series(LineSeries::new(com, BLACK.stroke_width(2))).map_err(|x| e(&x))?;
    }
    root.present().map_err(|x| e(&x))
}

/// `(frame, fitness before the search and after each round, relative to before)` of the
/// committed attempts, from the coordinator's trace.
fn convergence_data(dir: &Path) -> Vec<(u64, Vec<f64>)> {
    let Ok(lines) = read_traces_saying(dir, "search converged") else { return Vec::new() };
    let mut by_frame: std::collections::BTreeMap<u64, Vec<f64>> = Default::default();
    for l in &lines {
        let (Some(f), Some(list)) =
            (l.fields.get("frame").and_then(|v| v.as_u64()), l.fields.get("fitness_by_round").and_then(|v| v.as_str()))
        else {
            continue;
        };
        let start = l.fields.get("start_fitness").and_then(|v| v.as_f64()).filter(|s| *s > 0.0);
        let v: Vec<f64> = list.split(',').filter_map(|x| x.parse().ok()).collect();
        if let (Some(start), false) = (start, v.is_empty()) {
            by_frame.insert(f, std::iter::once(1.0).chain(v.iter().map(|x| x / start)).collect());
        }
    }
    by_frame.into_iter().collect()
}

fn convergence(dir: &Path, svg: &mut String) -> Result<(), PlotError> {
    let name = "convergence";
    let e = draw_err(name);
    let data = convergence_data(dir);
    let picked: Vec<&(u64, Vec<f64>)> = if data.len() <= 4 {
        data.iter().collect()
    } else {
        (1..=4).map(|k| &data[k * (data.len() - 1) / 5]).collect()
    };
    let rounds = picked.iter().map(|(_, v)| v.len().saturating_sub(1)).max().unwrap_or(1);
    let (lo, hi) = picked
        .iter()
        .flat_map(|(_, v)| v.iter().copied())
        .fold((f64::INFINITY, f64::NEG_INFINITY), |(a, b), v| (a.min(v), b.max(v)));
    let (lo, hi) = if lo.is_finite() { (lo, hi.max(lo + 1e-9)) } else { (0.0, 1.0) };
    let root = SVGBackend::with_string(svg, (800, 520)).into_drawing_area();
    root.fill(&WHITE).map_err(|x| e(&x))?;
    let root = root
        .titled(
            "Search convergence: fitness of the assembled posture, relative to the memory posture",
            ("sans-serif", 16),
        )
        .map_err(|x| e(&x))?;
    let (strip, body) = root.split_vertically(30);
    let labels: Vec<String> = picked.iter().map(|(frame, _)| format!("frame {frame}")).collect();
    let colours: Vec<RGBColor> = (0..picked.len())
        .map(|k| {
            let c = Palette99::pick(k).to_rgba();
            RGBColor(c.0, c.1, c.2)
        })
        .collect();
    let items: Vec<(&str, Swatch)> = labels.iter().zip(&colours).map(|(l, c)| (l.as_str(), Swatch::Line(*c))).collect();
    key(&strip, &items).map_err(|x| e(&x))?;
    let mut chart = ChartBuilder::on(&body)
        .margin(10)
        .margin_right(24)
        .x_label_area_size(40)
        .y_label_area_size(70)
        .build_cartesian_2d(0f64..(rounds.max(1) as f64), (lo - 0.05 * (hi - lo))..(hi + 0.05 * (hi - lo)))
        .map_err(|x| e(&x))?;
    mesh(&mut chart, "exchange round (0: before the search)", "fitness / fitness before the search", 10)
        .map_err(|x| e(&x))?;
    for ((_, v), col) in picked.iter().zip(&colours) {
        chart
            .draw_series(LineSeries::new(v.iter().enumerate().map(|(i, f)| (i as f64, *f)), col.stroke_width(2)))
            .map_err(|x| e(&x))?;
    }
    root.present().map_err(|x| e(&x))
}

/// Names of the plots, as written into `DIR/plots/`.
pub const PLOTS: [&str; 5] =
    ["joint_angles.svg", "com_path.svg", "com_time.svg", "stick_figures.svg", "convergence.svg"];

/// Writes "partial walk" in red into the top left corner of a drawn SVG.
fn mark_partial(svg: &str, frames: usize) -> String {
    let mark = format!(
        "<text x=\"8\" y=\"18\" font-family=\"sans-serif\" font-size=\"14\" fill=\"#cc0000\">partial walk: the {frames} frames a failed run committed</text>\n</svg>"
    );
    svg.replacen("</svg>", &mark, 1)
}

/// Renders an SVG file to PNG at `scale` (text with the system's fonts: a sans-serif family such
/// as DejaVu Sans, which Debian's fonts-dejavu-core provides).
pub fn svg_to_png(svg: &Path, png: &Path, scale: f32) -> Result<(), PlotError> {
    use resvg::{tiny_skia, usvg};
    let name = svg.file_name().map(|n| n.to_string_lossy().to_string()).unwrap_or_default();
    let e = draw_err(&name);
    let data = std::fs::read(svg).map_err(|x| e(&x))?;
    let mut opt = usvg::Options::default();
    let db = opt.fontdb_mut();
    db.load_system_fonts();
    let families: Vec<String> = db.faces().flat_map(|f| f.families.iter().map(|(n, _)| n.clone())).collect::<Vec<_>>();
    let Some(sans) = ["DejaVu Sans", "Liberation Sans", "Noto Sans", "FreeSans", "Arial"]
        .iter()
        .find(|f| families.iter().any(|n| n == *f))
        .map(|f| f.to_string())
        .or_else(|| families.first().cloned())
    else {
        return Err(PlotError::Draw {
            name: name.clone(),
            message: "no fonts on this system for the PNG's text (install one, e.g. Debian's fonts-dejavu-core)".into(),
        });
    };
    db.set_sans_serif_family(sans);
    let tree = usvg::Tree::from_data(&data, &opt).map_err(|x| e(&x))?;
    let size = tree.size().to_int_size().scale_by(scale).ok_or_else(|| e(&"empty image"))?;
    let mut pix = tiny_skia::Pixmap::new(size.width(), size.height()).ok_or_else(|| e(&"empty image"))?;
    pix.fill(tiny_skia::Color::WHITE);
    resvg::render(&tree, tiny_skia::Transform::from_scale(scale, scale), &mut pix.as_mut());
    let bytes = pix.encode_png().map_err(|x| e(&x))?;
    let parent = png.parent().unwrap_or(Path::new("."));
    let file = png.file_name().map(|n| n.to_string_lossy().to_string()).unwrap_or_default();
    crate::rundir::write_atomic(parent, &file, &bytes).map_err(|x| e(&x))
}

/// The largest magnitude of a drawn value (a position in metres, an angle in degrees, a margin):
/// far beyond any walk, and far enough below `f64::MAX` that no axis's span overflows.
const DRAWABLE: f64 = 1e100;

/// Refuses rows holding a value no chart can span, naming its line and column.
fn drawable(rows: &[Row], file: &str) -> Result<(), crate::rundir::ReadError> {
    let names: Vec<&str> = crate::rundir::HEADER.split(',').collect();
    for (i, r) in rows.iter().enumerate() {
        // The columns from `pelvis_x` on, in the file's order, up to `margin`; then the ZMP's.
        let drawn =
            r.p.iter().flat_map(|v| [v.x, v.y, v.z]).chain(r.angles).chain([r.com.x, r.com.y, r.com.z, r.margin]);
        let zmp = r.zmp.iter().flat_map(|z| z.iter().copied().zip(["zmp_x", "zmp_y", "zmp_margin"]));
        let named = drawn.zip(names[4..].iter().copied()).chain(zmp);
        if let Some((v, name)) = named.into_iter().find(|(v, _)| v.abs() > DRAWABLE) {
            return Err(crate::rundir::ReadError::Format {
                path: file.into(),
                message: format!(
                    "line {}: {name} is {v:e}, too large to draw (expected at most {DRAWABLE:e} in magnitude)",
                    i + 2
                ),
            });
        }
    }
    Ok(())
}

/// Writes the plots of a run into `DIR/plots/` (each through a temporary file and a rename).
/// With `png`, each SVG is also rendered to a PNG beside it, at twice its size (print quality).
pub fn plot_run(dir: &Path, reference: Option<&Reference>, png: bool) -> Result<Vec<std::path::PathBuf>, PlotError> {
    // A failed run's committed frames (`trajectory.partial.csv`) are drawn too, each plot marked.
    let (rows, partial) = match read_trajectory(dir) {
        Ok(rows) => (rows, false),
        Err(e) => {
            if !dir.join(crate::rundir::PARTIAL).exists() {
                return Err(e.into());
            }
            let text = crate::rundir::read_text(dir, crate::rundir::PARTIAL)?;
            (crate::rundir::parse_trajectory(&text, crate::rundir::PARTIAL)?, true)
        }
    };
    drawable(&rows, if partial { crate::rundir::PARTIAL } else { crate::rundir::TRAJECTORY })?;
    let breadth = crate::rundir::foot_breadth_of(dir, &rows);
    let out = dir.join(crate::rundir::PLOTS);
    std::fs::create_dir_all(&out).map_err(|x| draw_err(crate::rundir::PLOTS)(&x))?;
    // The plots are drawn at once (they read the same rows and write nothing in common), each
    // into its own text, then written in the order of [`PLOTS`] (each through a temporary file
    // and a rename, removed if a signal ends the process: `rundir::write_atomic`).
    let draw = |name: &str| -> Result<String, PlotError> {
        let mut svg = String::new();
        match name {
            "joint_angles.svg" => joint_angles(&rows, reference, &mut svg),
            "com_path.svg" => com_path(&rows, breadth, &mut svg),
            "stick_figures.svg" => stick_figures(&rows, &mut svg),
            "com_time.svg" => com_time(&rows, &mut svg),
            _ => convergence(dir, &mut svg),
        }?;
        Ok(if partial { mark_partial(&svg, rows.len()) } else { svg })
    };
    let drawn: Vec<Result<String, PlotError>> = std::thread::scope(|s| {
        let handles: Vec<_> = PLOTS.iter().map(|name| s.spawn(move || draw(name))).collect();
        handles.into_iter().map(|h| h.join().unwrap_or_else(|p| std::panic::resume_unwind(p))).collect()
    });
    // The first failure in plot order; nothing is written then.
    let drawn = drawn.into_iter().collect::<Result<Vec<String>, PlotError>>()?;
    let mut written = Vec::new();
    for (name, svg) in PLOTS.iter().zip(drawn) {
        crate::rundir::write_atomic(&out, name, svg.as_bytes()).map_err(|x| draw_err(name)(&x))?;
        written.push(out.join(name));
        if png {
            let target = out.join(name).with_extension("png");
            svg_to_png(&out.join(name), &target, 2.0)?;
            written.push(target);
        }
    }
    Ok(written)
}
