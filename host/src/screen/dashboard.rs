//! The live dashboard: a pure function of the monitor's state, so that it
//! renders the same on a terminal and on ratatui's test backend.
//!
//! From the top: who is connected; the alarm banner (red with the word in
//! large letters when the device alarms, green when it is known safe,
//! yellow when nothing current is known — unknown is never shown as safe);
//! per actuator readings and forces beside the tip drawn against the
//! admissible circle; wrench and deflection; the device's faults and log
//! lines; the link's health.

use std::time::{Duration, Instant};

use protocol::{EstimateFrame, LogLevel};
use ratatui::{
    Frame,
    layout::{Alignment, Constraint, Layout, Rect},
    style::{Color, Modifier, Style, Stylize},
    symbols::Marker,
    text::{Line, Span, Text},
    widgets::{
        Block, Cell, Paragraph, Row, Table,
        canvas::{Canvas, Circle, Line as CanvasLine, Points},
    },
};

use super::display::{num, status_text};
use crate::link::state::{Connection, MonitorState};

/// Force at which an actuator's bar is full, unless a force is larger.
const BAR_FULL_MN: f32 = 500.0;

/// What the dashboard shows besides the state.
#[derive(Debug, Clone, Copy)]
pub struct View<'a> {
    /// The time to show the state at.
    pub now: Instant,
    /// Since the monitor started.
    pub elapsed: Duration,
    /// Files being recorded.
    pub recording: &'a [String],
    /// The last thing that happened to the link ("reconnected to …").
    pub notice: &'a str,
}

/// Draws the whole dashboard into `frame`.
pub fn render(frame: &mut Frame, state: &MonitorState, view: &View) {
    let current = state.current(view.now);
    // On a short terminal the banner gives up its bottom margin to the readings.
    let banner_height = if frame.area().height >= 30 { 4 } else { 3 };
    let [title, banner, middle, link, footer] = Layout::vertical([
        Constraint::Length(1),
        Constraint::Length(banner_height),
        Constraint::Fill(1),
        Constraint::Length(3),
        Constraint::Length(1),
    ])
    .areas(frame.area());
    frame.render_widget(title_line(state, view), title);
    frame.render_widget(alarm_banner(state, current), banner);

    // Twice as wide as tall in cells is about square on screen.
    let canvas_width = middle
        .height
        .saturating_sub(2)
        .saturating_mul(2)
        .saturating_add(2)
        .min(middle.width / 2);
    let [left, right] =
        Layout::horizontal([Constraint::Fill(1), Constraint::Length(canvas_width)]).areas(middle);
    let n = current.map_or(0, |f| f.forces_mn.len()) as u16;
    let [actuators, task, device] = Layout::vertical([
        Constraint::Length(n.max(1) + 3),
        Constraint::Length(8),
        Constraint::Fill(1),
    ])
    .areas(left);
    frame.render_widget(actuator_table(current), actuators);
    let [wrench, deflection] =
        Layout::horizontal([Constraint::Fill(1), Constraint::Fill(1)]).areas(task);
    frame.render_widget(wrench_panel(current), wrench);
    frame.render_widget(deflection_panel(current), deflection);
    frame.render_widget(device_panel(state), device);
    tip_canvas(frame, right, state, current);

    frame.render_widget(link_panel(state, view), link);
    frame.render_widget(footer_line(view), footer);
}

fn title_line(state: &MonitorState, view: &View) -> Paragraph<'static> {
    let mut parts = vec!["otosense monitor".to_string()];
    parts.push(match &state.connection {
        Some(Connection::Connected(p)) => p.clone(),
        Some(Connection::Disconnected(p)) => format!("{p} (disconnected)"),
        None => "not connected".to_string(),
    });
    match &state.device {
        Some(d) => {
            parts.push(format!("firmware {}", d.firmware_version));
            parts.push(state.calibration_text());
            parts.push(format!("{} actuators", d.n_actuators));
        }
        None => parts.push("waiting for the device's hello".to_string()),
    }
    parts.push(format!("{:.0} s", view.elapsed.as_secs_f64()));
    Paragraph::new(format!(" {}", parts.join(" · "))).style(Style::new().reversed())
}

fn alarm_banner(state: &MonitorState, current: Option<&EstimateFrame>) -> Paragraph<'static> {
    let faults = status_text(state.status_word());
    let radius = state.settings().admissible_radius_mm;
    let (word, colors, details) = match current {
        Some(f) if f.alarm => {
            let why = if f.tip_mm > radius {
                format!("tip {} mm beyond {radius} mm", num(f.tip_mm, 2))
            } else if f.status == 0 && !(f.tip_bound_mm <= radius) {
                // The alarm judges the bound: the tip could be beyond.
                format!(
                    "tip {} mm, could be {} mm: beyond {radius} mm",
                    num(f.tip_mm, 2),
                    num(f.tip_bound_mm, 2)
                )
            } else if f.status != 0 {
                "estimate not trusted".to_string()
            } else {
                format!("tip {} mm", num(f.tip_mm, 2))
            };
            ("ALARM", (Color::White, Color::Red), [why, faults])
        }
        Some(f) => {
            let tip = format!(
                "tip {} mm, at most {} mm: within {radius} mm",
                num(f.tip_mm, 2),
                num(f.tip_bound_mm, 2)
            );
            ("OK", (Color::Black, Color::Green), [tip, faults])
        }
        None => {
            let why = match (&state.connection, state.unverified()) {
                (Some(Connection::Disconnected(p)), _) => {
                    format!("disconnected from {p}; retrying")
                }
                (_, Some(why)) => why,
                _ if state.latest.is_some() => "no frame for over half a second".to_string(),
                _ => "no frame received yet".to_string(),
            };
            let safety = "the tip is not known to be safe".to_string();
            ("NO DATA", (Color::Black, Color::Yellow), [why, safety])
        }
    };
    let rows = big_text(word);
    // Equal widths, so that centring keeps the big letters' rows aligned.
    let width = details.iter().map(|d| d.chars().count()).max().unwrap_or(0);
    let lines: Vec<Line> = std::iter::once(Line::raw(""))
        .chain(rows.into_iter().zip(details).map(|(big, detail)| {
            Line::from(vec![
                Span::raw(big).add_modifier(Modifier::BOLD),
                Span::raw("   "),
                Span::raw(format!("{detail:<width$}")),
            ])
        }))
        .collect();
    let (fg, bg) = colors;
    Paragraph::new(Text::from(lines))
        .alignment(Alignment::Center)
        .style(Style::new().fg(fg).bg(bg))
}

/// `word` in letters two rows tall (the letters the banner needs).
fn big_text(word: &str) -> [String; 2] {
    let mut rows = [String::new(), String::new()];
    for (i, c) in word.chars().enumerate() {
        let glyph = match c {
            'A' => ["▄▀█", "█▀█"],
            'L' => ["█  ", "█▄▄"],
            'R' => ["█▀█", "█▀▄"],
            'M' => ["█▀▄▀█", "█ ▀ █"],
            'O' => ["█▀█", "█▄█"],
            'K' => ["█▄▀", "█ █"],
            'N' => ["█▄ █", "█ ▀█"],
            'D' => ["█▀▄", "█▄▀"],
            'T' => ["▀█▀", " █ "],
            _ => [" ", " "],
        };
        for (row, part) in rows.iter_mut().zip(glyph) {
            if i > 0 {
                row.push(' ');
            }
            row.push_str(part);
        }
    }
    rows
}

fn actuator_table(current: Option<&EstimateFrame>) -> Table<'static> {
    let header = Row::new(["#", "volume µL", "pressure kPa", "contact", "force mN", ""])
        .style(Style::new().bold());
    let rows: Vec<Row> = current
        .map(|f| {
            let full = f
                .forces_mn
                .iter()
                .copied()
                .filter(|x| x.is_finite())
                .fold(BAR_FULL_MN, f32::max);
            (0..f.forces_mn.len())
                .map(|i| {
                    let value = |v: &[f32], d| num(v.get(i).copied().unwrap_or(f32::NAN), d);
                    let force = f.forces_mn.get(i).copied().unwrap_or(f32::NAN);
                    let contact = if !force.is_finite() {
                        Cell::from("—")
                    } else if f.contact & (1 << i) != 0 {
                        Cell::from("● yes").green()
                    } else {
                        Cell::from("○ no").dark_gray()
                    };
                    Row::new([
                        Cell::from(format!("{}", i + 1)),
                        Cell::from(format!("{:>9}", value(&f.volumes_ul, 1))),
                        Cell::from(format!("{:>12}", value(&f.pressures_kpa, 3))),
                        contact,
                        Cell::from(format!("{:>8}", value(&f.forces_mn, 1))),
                        Cell::from(bar(force / full, 16)).cyan(),
                    ])
                })
                .collect()
        })
        .unwrap_or_default();
    let widths = [
        Constraint::Length(2),
        Constraint::Length(9),
        Constraint::Length(12),
        Constraint::Length(7),
        Constraint::Length(8),
        Constraint::Fill(1),
    ];
    Table::new(rows, widths)
        .header(header)
        .block(Block::bordered().title(" actuators "))
}

/// A horizontal bar `width` cells long, filled to `share` (0..1) in eighths.
fn bar(share: f32, width: usize) -> String {
    if !share.is_finite() || share <= 0.0 {
        return String::new();
    }
    let eighths = (share.min(1.0) * (width * 8) as f32).round() as usize;
    let partial = ["", "▏", "▎", "▍", "▌", "▋", "▊", "▉"][eighths % 8];
    "█".repeat(eighths / 8) + partial
}

fn quantity_lines(items: &[(&str, String, &str)]) -> Text<'static> {
    items
        .iter()
        .map(|(name, value, unit)| Line::from(format!(" {name:<4}{value:>10} {unit}")))
        .collect::<Vec<_>>()
        .into()
}

fn wrench_panel(current: Option<&EstimateFrame>) -> Paragraph<'static> {
    let w = current.map(|f| f.wrench);
    let get = |pick: fn(&protocol::Wrench) -> f32, d| num(w.as_ref().map_or(f32::NAN, pick), d);
    let text = quantity_lines(&[
        ("fx", get(|w| w.fx_mn, 1), "mN"),
        ("fy", get(|w| w.fy_mn, 1), "mN"),
        ("tx", get(|w| w.tx_nmm, 3), "N·mm"),
        ("ty", get(|w| w.ty_nmm, 3), "N·mm"),
    ]);
    Paragraph::new(text).block(Block::bordered().title(" wrench "))
}

fn deflection_panel(current: Option<&EstimateFrame>) -> Paragraph<'static> {
    let d = current.map(|f| f.deflection);
    let get = |pick: fn(&protocol::Deflection) -> f32, d_: usize| {
        num(d.as_ref().map_or(f32::NAN, pick), d_)
    };
    let tip = current.map_or(f32::NAN, |f| f.tip_mm);
    let bound = current.map_or(f32::NAN, |f| f.tip_bound_mm);
    let text = quantity_lines(&[
        ("dx", get(|d| d.dx_mm, 3), "mm"),
        ("dy", get(|d| d.dy_mm, 3), "mm"),
        ("θx", get(|d| d.thx_rad.to_degrees(), 2), "°"),
        ("θy", get(|d| d.thy_rad.to_degrees(), 2), "°"),
        ("tip", num(tip, 3), "mm"),
        ("≤ 95 %", num(bound, 3), "mm"),
    ]);
    Paragraph::new(text).block(Block::bordered().title(" deflection "))
}

fn tip_canvas(
    frame: &mut Frame,
    area: Rect,
    state: &MonitorState,
    current: Option<&EstimateFrame>,
) {
    let radius_mm = state.settings().admissible_radius_mm;
    let radius = f64::from(radius_mm);
    let farthest = state
        .trail
        .iter()
        .map(|[x, y]| f64::from(x.hypot(*y)))
        .fold(0.0, f64::max);
    let half_height = (radius * 1.3).max(farthest * 1.1);
    // Cells are about twice as tall as wide: equal mm per cell side keeps the circle round.
    let inner = (area.width.saturating_sub(2), area.height.saturating_sub(2));
    let half_width = half_height * f64::from(inner.0) / (2.0 * f64::from(inner.1.max(1)));
    // An old trail would look like the present: drawn only while data is current.
    let trail: Vec<(f64, f64)> = state
        .trail
        .iter()
        .filter(|_| current.is_some())
        .map(|[x, y]| (f64::from(*x), f64::from(*y)))
        .collect();
    let now = current.and_then(|_| trail.last().copied());
    let outside = current.is_some_and(|f| f.tip_mm > radius_mm);
    // The bound's reach beyond the estimate, drawn around the dot: where
    // the true tip may be (one-sided 95 %).
    let spread = current
        .map(|f| f64::from(f.tip_bound_mm - f.tip_mm))
        .filter(|s| s.is_finite() && *s > 0.0);
    let canvas = Canvas::default()
        .block(Block::bordered().title(" tip (mm) "))
        .marker(Marker::Braille)
        .x_bounds([-half_width, half_width])
        .y_bounds([-half_height, half_height])
        .paint(move |ctx| {
            let axis = Color::DarkGray;
            ctx.draw(&CanvasLine::new(-half_width, 0.0, half_width, 0.0, axis));
            ctx.draw(&CanvasLine::new(0.0, -half_height, 0.0, half_height, axis));
            ctx.draw(&Circle::new(0.0, 0.0, radius, Color::Yellow));
            ctx.layer();
            ctx.draw(&Points::new(&trail, Color::Cyan));
            ctx.layer();
            if let (Some((x, y)), Some(spread)) = (now, spread) {
                ctx.draw(&Circle::new(x, y, spread, Color::Magenta));
            }
            if let Some((x, y)) = now {
                let color = if outside { Color::Red } else { Color::White };
                ctx.print(x, y, Line::from("●").fg(color));
            }
            ctx.print(
                -half_width,
                -half_height,
                Line::from(format!("r {radius:.2} mm")).yellow(),
            );
        });
    frame.render_widget(canvas, area);
}

fn link_panel(state: &MonitorState, view: &View) -> Paragraph<'static> {
    let f = &state.frames;
    let dropped = state.latest.as_ref().map_or(0, |l| l.frames_dropped);
    let link = &state.link;
    let counts = format!(
        " {:.0} fps · frames {} · lost {} · dropped by device {} · corrupted {} ({} B) · alarms {}",
        state.frame_rate(view.now),
        f.received,
        f.lost,
        dropped,
        link.corrupted_frames(),
        link.corrupted_bytes,
        f.alarms,
    );
    Paragraph::new(counts).block(Block::bordered().title(" link "))
}

/// Active faults, then the device's last log lines.
fn device_panel(state: &MonitorState) -> Paragraph<'static> {
    let faults = status_text(state.status_word());
    let faults = if faults == "ok" {
        Span::raw("none").green()
    } else {
        Span::raw(faults).red().bold()
    };
    let mut lines = vec![Line::from(vec![Span::raw(" faults  "), faults])];
    if let Some((before, after)) = state.calibration_changed {
        let restarts = state.frames.restarts;
        lines.push(
            Line::from(format!(
                " CALIBRATION CHANGED from {before:08x} to {after:08x} ({restarts} restarts)"
            ))
            .red()
            .bold(),
        );
    }
    for (level, text) in &state.log {
        let label = format!(" {:<7} {text}", format!("{level:?}").to_lowercase());
        lines.push(match level {
            LogLevel::Error | LogLevel::Warn => Line::from(label).yellow(),
            _ => Line::from(label).dark_gray(),
        });
    }
    Paragraph::new(lines).block(Block::bordered().title(" device "))
}

fn footer_line(view: &View) -> Paragraph<'static> {
    let recording = if view.recording.is_empty() {
        "not recording".to_string()
    } else {
        format!("recording {}", view.recording.join(", "))
    };
    let mut line = format!(" q quit · {recording}");
    if !view.notice.is_empty() {
        line += &format!(" · {}", view.notice);
    }
    Paragraph::new(line).dark_gray()
}
