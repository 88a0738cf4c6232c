//! `monitor --headless` (or stdout not a terminal): one status line a second.

use std::time::{Duration, Instant};

use super::display::{num, status_text};
use crate::link::state::{Connection, MonitorState};

/// The line for `state` at `now`, `elapsed` after the start.
pub fn status_line(state: &MonitorState, now: Instant, elapsed: Duration) -> String {
    let f = &state.frames;
    let mut line = format!(
        "{:.1} s · {:.0} fps · {} frames · {} lost · {} corrupted",
        elapsed.as_secs_f64(),
        state.frame_rate(now),
        f.received,
        f.lost,
        state.link.corrupted_frames(),
    );
    match state.current(now) {
        Some(frame) => {
            let alarm = if frame.alarm { "ALARM" } else { "ok" };
            line += &format!(
                " · tip {} mm · {alarm} · {}",
                num(frame.tip_mm, 3),
                status_text(state.status_word())
            );
        }
        None => {
            let why = match (&state.connection, state.unverified()) {
                (Some(Connection::Disconnected(_)), _) => "disconnected".to_string(),
                (_, Some(why)) => format!("not known safe: {why}"),
                _ => "no data".to_string(),
            };
            line += &format!(" · {why}");
        }
    }
    line
}
