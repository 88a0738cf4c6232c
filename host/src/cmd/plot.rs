//! `otosense plot`: estimates against reference over time, as in the
//! paper's Figs. 8, 10 and 11. One panel per quantity, x quantities on the
//! left and y on the right, alarm periods shaded. Drawn with plotters'
//! bitmap backend and the DejaVu Sans font shipped in `host/assets`, so it
//! needs no system fonts.

use std::path::Path;

use estimator_core::Settings;
use plotters::{
    coord::Shift,
    prelude::*,
    style::{FontStyle, register_font},
};

use crate::{
    error::{Error, Result},
    table::Table,
};

const FONT: &[u8] = include_bytes!("../../assets/DejaVuSans.ttf");
const FAMILY: &str = "sans-serif";

/// Default figure: this wide, and this tall per row of panels, plus a title band.
const WIDTH: u32 = 1600;
const ROW_HEIGHT: u32 = 300;
const TITLE_HEIGHT: u32 = 70;

const ESTIMATE_COLOR: RGBColor = RGBColor(31, 119, 180);
const REFERENCE_COLOR: RGBColor = RGBColor(255, 150, 50);
const ALARM_COLOR: RGBColor = RGBColor(214, 39, 40);
/// The tip's bound: the estimate's blue, light.
const BAND_COLOR: RGBColor = RGBColor(120, 170, 230);

/// Larger magnitudes are off every scale: such a value is drawn as a gap
/// (and such a time refused), so that every axis stays finite.
const LIMIT: f64 = 1e300;

/// A column of samples: `(t_s, value)`, `None` where the cell is empty.
type Series = Vec<(f64, Option<f64>)>;

/// One panel: what it shows, its two curves, and a limit to draw.
struct Panel {
    label: String,
    unit: &'static str,
    estimate: Series,
    reference: Option<Series>,
    /// The admissible radius, on the tip's panel.
    limit: Option<f64>,
    /// The tip's one-sided 95 % bound, shaded between it and the estimate.
    band: Option<Series>,
}

/// Plots `estimates` (and `reference`) into the PNG `output`; `size` is
/// `(width, height)` in pixels, by default as tall as the panels need.
pub fn run(
    estimates: &Path,
    reference: Option<&Path>,
    output: &Path,
    size: Option<(u32, u32)>,
    settings: &Settings<f32>,
) -> Result<()> {
    let est = Table::read(estimates)?;
    let refr = reference.map(Table::read).transpose()?;
    let panels = panels(&est, refr.as_ref(), settings)?;
    let alarms = alarm_spans(&est)?;
    let rows = layout(&panels).0 as u32;
    let (width, height) = size.unwrap_or((WIDTH, TITLE_HEIGHT + rows * ROW_HEIGHT));
    let title = match reference {
        Some(r) => format!("{} against {}", file_name(estimates), file_name(r)),
        None => file_name(estimates),
    };
    draw(
        output,
        (width, height),
        &title,
        &panels,
        &alarms,
        refr.is_some(),
    )
    .map_err(|e| Error::io(output, std::io::Error::other(format!("cannot draw: {e}"))))
}

fn file_name(path: &Path) -> String {
    path.file_name().map_or_else(
        || path.display().to_string(),
        |n| n.to_string_lossy().into_owned(),
    )
}

/// Quantities in panel order with their units: actuator forces, then the
/// task-space pairs, then the tip.
fn quantities(n: usize) -> Vec<(String, String, &'static str)> {
    let mut q: Vec<(String, String, &'static str)> = (1..=n)
        .map(|i| (format!("f{i}_mn"), format!("f{i}"), "mN"))
        .collect();
    for (column, label, unit) in [
        ("fx_mn", "fx", "mN"),
        ("fy_mn", "fy", "mN"),
        ("tx_nmm", "τx", "N·mm"),
        ("ty_nmm", "τy", "N·mm"),
        ("dx_mm", "dx", "mm"),
        ("dy_mm", "dy", "mm"),
        ("thx_deg", "θx", "°"),
        ("thy_deg", "θy", "°"),
        ("tip_mm", "tip", "mm"),
    ] {
        q.push((column.to_string(), label.to_string(), unit));
    }
    q
}

fn series(table: &Table, column: &str) -> Result<Option<Series>> {
    let Some(field) = table.header.find(column) else {
        return Ok(None);
    };
    let t = table.header.require("t_s")?;
    (0..table.len())
        .map(|r| {
            let time = table.number(r, t)?;
            if !(time.abs() <= LIMIT) {
                let line = table.line(r);
                let message = "t_s is not a usable time";
                return Err(Error::input(&table.path, line, Some(t as u64 + 1), message));
            }
            let value = table.cell(r, field)?.filter(|v| v.abs() <= LIMIT);
            Ok((time, value))
        })
        .collect::<Result<_>>()
        .map(Some)
}

/// The reference tip deflection, from the reference deflection.
fn reference_tip(table: &Table, lever_mm: f64) -> Result<Option<Series>> {
    let (Some(times), Some(tips)) = (series(table, "t_s")?, table.tip_from_deflection(lever_mm)?)
    else {
        return Ok(None);
    };
    let tip = times
        .iter()
        .zip(tips)
        .map(|(&(t, _), tip)| (t, tip.filter(|v| v.abs() <= LIMIT)))
        .collect();
    Ok(Some(tip))
}

/// Every quantity of the estimates, or, given a reference, those the
/// reference has too.
fn panels(est: &Table, refr: Option<&Table>, settings: &Settings<f32>) -> Result<Vec<Panel>> {
    let n = est.header.actuator_columns().max(
        (1..)
            .take_while(|i| est.header.find(&format!("f{i}_mn")).is_some())
            .count(),
    );
    let mut panels = Vec::new();
    for (column, label, unit) in quantities(n) {
        let Some(estimate) = series(est, &column)? else {
            continue;
        };
        let reference = match refr {
            Some(r) if column == "tip_mm" => reference_tip(r, f64::from(settings.lever_mm))?,
            Some(r) => series(r, &column)?,
            None => None,
        };
        if refr.is_some() && reference.is_none() {
            continue;
        }
        let tip = column == "tip_mm";
        let limit = tip.then_some(f64::from(settings.admissible_radius_mm));
        let band = if tip {
            series(est, "tip_bound_mm")?
        } else {
            None
        };
        panels.push(Panel {
            label,
            unit,
            estimate,
            reference,
            limit,
            band,
        });
    }
    if panels.is_empty() {
        let message = match refr {
            Some(r) => format!(
                "no quantity in common with the reference {}",
                r.path.display()
            ),
            None => "no estimate columns (f1_mn.., fx_mn.., dx_mm.., tip_mm)".to_string(),
        };
        return Err(Error::input(&est.path, Some(1), None, message));
    }
    Ok(panels)
}

/// Panels that share rows: forces, then each x/y pair, then the tip.
fn groups(panels: &[Panel]) -> Vec<&[Panel]> {
    let group = |p: &Panel| match p.label.as_str() {
        "fx" | "fy" => 1,
        "τx" | "τy" => 2,
        "dx" | "dy" => 3,
        "θx" | "θy" => 4,
        "tip" => 5,
        _ => 0,
    };
    panels.chunk_by(|a, b| group(a) == group(b)).collect()
}

/// Rows and columns of panels: two columns, a group starting a new row;
/// one column for a single panel.
fn layout(panels: &[Panel]) -> (usize, usize) {
    let columns = if panels.len() == 1 { 1 } else { 2 };
    let rows = groups(panels)
        .iter()
        .map(|g| g.len().div_ceil(columns))
        .sum();
    (rows, columns)
}

/// The times the alarm was up: `[start, end)` of each run of alarmed rows.
fn alarm_spans(est: &Table) -> Result<Vec<(f64, f64)>> {
    let Some(alarm) = series(est, "alarm")? else {
        return Ok(Vec::new());
    };
    let mut spans = Vec::new();
    let mut start = None;
    for &(t, a) in &alarm {
        match (a.is_some_and(|a| a > 0.5), start) {
            (true, None) => start = Some(t),
            (false, Some(s)) => {
                spans.push((s, t));
                start = None;
            }
            _ => {}
        }
    }
    if let (Some(s), Some(&(end, _))) = (start, alarm.last()) {
        spans.push((s, end));
    }
    Ok(spans)
}

type DrawResult = std::result::Result<(), Box<dyn std::error::Error>>;

fn draw(
    output: &Path,
    size: (u32, u32),
    title: &str,
    panels: &[Panel],
    alarms: &[(f64, f64)],
    with_reference: bool,
) -> DrawResult {
    register_font(FAMILY, FontStyle::Normal, FONT).map_err(|_| "the shipped font is invalid")?;
    let root = BitMapBackend::new(output, size).into_drawing_area();
    root.fill(&WHITE)?;
    let title_height = TITLE_HEIGHT.min(size.1 / 4);
    let (head, body) = root.split_vertically(title_height);
    let band = panels.iter().any(|p| p.band.is_some());
    legend(&head, title, with_reference, band, !alarms.is_empty())?;

    let (rows, columns) = layout(panels);
    let cells = body.split_evenly((rows, columns));
    let mut cell = cells.iter();
    for group in groups(panels) {
        for pair in group.chunks(columns) {
            for slot in 0..columns {
                let Some(area) = cell.next() else { break };
                if let Some(panel) = pair.get(slot) {
                    draw_panel(area, panel, alarms)?;
                }
            }
        }
    }
    root.present()?;
    Ok(())
}

/// The title and a legend of the line styles, across the top.
fn legend(
    area: &DrawingArea<BitMapBackend, Shift>,
    title: &str,
    reference: bool,
    band: bool,
    alarms: bool,
) -> DrawResult {
    let (w, h) = area.dim_in_pixel();
    let (w, h) = (w as i32, h as i32);
    let text = |size: f64| (FAMILY, size).into_font().color(&BLACK);
    area.draw(&Text::new(title.to_string(), (30, h / 2 - 14), text(26.0)))?;
    let mut x = w - 30;
    let mut items = vec![("estimate", ShapeStyle::from(ESTIMATE_COLOR).stroke_width(3))];
    if reference {
        items.push((
            "reference",
            ShapeStyle::from(REFERENCE_COLOR).stroke_width(3),
        ));
    }
    let y = h / 2;
    let mut boxes = Vec::new();
    if band {
        boxes.push(("tip bound, 95 %", BAND_COLOR.mix(0.6), 250));
    }
    if alarms {
        boxes.push(("alarm", ALARM_COLOR.mix(0.18), 190));
    }
    for (name, color, width) in boxes.into_iter().rev() {
        x -= width;
        area.draw(&Rectangle::new(
            [(x, y - 10), (x + 40, y + 10)],
            color.filled(),
        ))?;
        area.draw(&Text::new(name, (x + 50, y - 10), text(20.0)))?;
    }
    for (name, style) in items.into_iter().rev() {
        x -= 200;
        area.draw(&PathElement::new(vec![(x, y), (x + 40, y)], style))?;
        area.draw(&Text::new(name, (x + 50, y - 10), text(20.0)))?;
    }
    Ok(())
}

fn draw_panel(
    area: &DrawingArea<BitMapBackend, Shift>,
    panel: &Panel,
    alarms: &[(f64, f64)],
) -> DrawResult {
    let all = panel
        .estimate
        .iter()
        .chain(panel.reference.iter().flatten())
        .chain(panel.band.iter().flatten());
    let (mut t0, mut t1, mut lo, mut hi) = (
        f64::INFINITY,
        f64::NEG_INFINITY,
        f64::INFINITY,
        f64::NEG_INFINITY,
    );
    for &(t, y) in all {
        t0 = t0.min(t);
        t1 = t1.max(t);
        if let Some(y) = y.filter(|y| y.is_finite()) {
            lo = lo.min(y);
            hi = hi.max(y);
        }
    }
    if let Some(limit) = panel.limit {
        // Room above the limit line for its label.
        (lo, hi) = (lo.min(0.0), hi.max(limit));
        hi = hi.max(limit + 0.15 * (hi - lo));
    }
    let (t0, t1) = axis(t0, t1, 0.0, if t0 < t1 { 0.0 } else { 0.5 });
    let (lo, hi) = axis(lo, hi, 0.08, 1e-3);

    let mut chart = ChartBuilder::on(area)
        .margin_left(10)
        .margin_right(25)
        .margin_top(8)
        .margin_bottom(6)
        .caption(&panel.label, (FAMILY, 22))
        .x_label_area_size(42)
        .y_label_area_size(78)
        .build_cartesian_2d(t0..t1, lo..hi)?;
    chart
        .configure_mesh()
        .x_desc("t (s)")
        .y_desc(format!("{} ({})", panel.label, panel.unit))
        .label_style((FAMILY, 15))
        .axis_desc_style((FAMILY, 17))
        .light_line_style(TRANSPARENT)
        .bold_line_style(RGBColor(225, 225, 225))
        .x_labels(8)
        .y_labels(6)
        .x_label_formatter(&|t| format_tick(*t))
        .y_label_formatter(&|y| format_tick(*y))
        .draw()?;
    chart.draw_series(alarms.iter().map(|&(a, b)| {
        Rectangle::new(
            [(a.max(t0), lo), (b.min(t1), hi)],
            ALARM_COLOR.mix(0.15).filled(),
        )
    }))?;
    if let Some(band) = &panel.band {
        for run in band_segments(&panel.estimate, band) {
            chart.draw_series([Polygon::new(run, BAND_COLOR.mix(0.6).filled())])?;
        }
        for run in segments(band) {
            chart.draw_series(LineSeries::new(run, BAND_COLOR.stroke_width(1)))?;
        }
    }
    // The reference wide and dark beneath, the estimate thin on top: where
    // they agree the estimate runs inside the reference's stroke.
    if let Some(reference) = &panel.reference {
        for run in segments(reference) {
            chart.draw_series(strokes(&run, REFERENCE_COLOR.stroke_width(4)))?;
        }
    }
    for run in segments(&panel.estimate) {
        chart.draw_series(LineSeries::new(run, ESTIMATE_COLOR.stroke_width(1)))?;
    }
    if let Some(limit) = panel.limit {
        let style = ALARM_COLOR.stroke_width(2);
        chart.draw_series(DashedLineSeries::new(
            [(t0, limit), (t1, limit)],
            10,
            6,
            style,
        ))?;
        let label = format!("admissible {} mm", format_tick(limit));
        let font = (FAMILY, 15).into_font().color(&ALARM_COLOR);
        let at = (t0 + (t1 - t0) * 0.01, limit + 0.1 * (hi - lo));
        chart.draw_series([Text::new(label, at, font)])?;
    }
    Ok(())
}

/// The data's `lo..=hi` (within ±[`LIMIT`]) as an axis: `share` of the
/// span (at least `least`) added on each side, never empty, on which
/// plotters would loop forever. No data at all gives -1..1.
fn axis(lo: f64, hi: f64, share: f64, least: f64) -> (f64, f64) {
    if !(lo <= hi) {
        return (-1.0, 1.0);
    }
    let magnitude = lo.abs().max(hi.abs());
    // The last term keeps the span above the spacing of floats this large.
    let pad = ((hi - lo) * share).max(least).max(magnitude * 1e-9);
    (lo - pad, hi + pad)
}

/// Tick labels without trailing noise: `0.5`, `120`, `-0.025`.
fn format_tick(y: f64) -> String {
    let text = format!("{y:.3}");
    let text = text.trim_end_matches('0').trim_end_matches('.');
    if text == "-0" {
        "0".to_string()
    } else {
        text.to_string()
    }
}

/// A wide line as separate strokes: plotters joins the segments of one wide
/// path with miters, which shoot far out of the panel where noisy data turns
/// sharply.
fn strokes(
    run: &[(f64, f64)],
    style: ShapeStyle,
) -> impl Iterator<Item = PathElement<(f64, f64)>> + '_ {
    run.windows(2)
        .map(move |pair| PathElement::new(pair.to_vec(), style))
}

/// The runs of a series between empty cells, each a line of its own.
/// The band between `estimate` and `bound` as polygons, one per run where
/// both are known: along the estimate, then back along the bound.
fn band_segments(estimate: &Series, bound: &Series) -> Vec<Vec<(f64, f64)>> {
    let pairs: Vec<_> = estimate
        .iter()
        .zip(bound)
        .map(|(&(t, e), &(_, b))| (t, e.zip(b)))
        .collect();
    pairs
        .split(|(_, v)| !v.is_some_and(|(e, b)| e.is_finite() && b.is_finite()))
        .filter(|run| run.len() > 1)
        .map(|run| {
            let known = || run.iter().filter_map(|&(t, v)| Some((t, v?)));
            let lower = known().map(|(t, (e, _))| (t, e));
            let upper: Vec<_> = known().map(|(t, (_, b))| (t, b)).collect();
            lower.chain(upper.into_iter().rev()).collect()
        })
        .collect()
}

fn segments(series: &Series) -> Vec<Vec<(f64, f64)>> {
    series
        .split(|(_, y)| !y.is_some_and(f64::is_finite))
        .filter(|run| !run.is_empty())
        .map(|run| run.iter().filter_map(|&(t, y)| Some((t, y?))).collect())
        .collect()
}
