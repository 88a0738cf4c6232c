//! The dashboard on ratatui's test backend, against reviewed snapshots in
//! `tests/snapshots/` (run with `UPDATE_SNAPSHOTS=1` to rewrite them, then
//! review the diff).

use std::{
    path::PathBuf,
    time::{Duration, Instant},
};

use otosense::{
    link::{Session, state::Connection},
    screen::dashboard::{View, render},
};
use protocol::{DeviceMessage, LogLevel, heapless};
use ratatui::{Terminal, backend::TestBackend, buffer::Buffer, style::Color};

use crate::fake::{estimate, frame, hello};

const SIZE: (u16, u16) = (100, 30);

/// A session that has seen a hello and 60 frames 5 ms apart, the last at `now`.
fn session(last: impl Fn(&mut protocol::EstimateFrame), now: Instant) -> Session {
    let mut session = Session::new();
    session.state.connection = Some(Connection::Connected("/dev/ttyACM0".into()));
    session.push(&frame(&hello(1)), now - Duration::from_secs(1));
    for seq in 0..60u32 {
        let mut f = estimate(seq);
        f.alarm = false;
        if seq == 59 {
            last(&mut f);
        }
        let at = now - Duration::from_millis(5 * u64::from(59 - seq));
        session.push(&frame(&DeviceMessage::Estimate(f)), at);
    }
    session
}

fn draw(session: &Session, now: Instant) -> Buffer {
    let mut terminal = Terminal::new(TestBackend::new(SIZE.0, SIZE.1)).expect("terminal");
    let files = ["run.csv".to_string(), "run.mcap".to_string()];
    let view = View {
        now,
        elapsed: Duration::from_secs(12),
        recording: &files,
        notice: "connected to /dev/ttyACM0",
    };
    terminal
        .draw(|f| render(f, &session.state, &view))
        .expect("draw");
    terminal.backend().buffer().clone()
}

fn text(buffer: &Buffer) -> String {
    let area = buffer.area;
    let mut out = String::new();
    for y in 0..area.height {
        let line: String = (0..area.width)
            .map(|x| buffer[(x, y)].symbol().to_string())
            .collect();
        out += line.trim_end();
        out.push('\n');
    }
    out
}

fn check(name: &str, buffer: &Buffer) {
    let path = PathBuf::from(env!("CARGO_MANIFEST_DIR"))
        .join("tests/snapshots")
        .join(format!("{name}.txt"));
    let got = text(buffer);
    if std::env::var_os("UPDATE_SNAPSHOTS").is_some() {
        std::fs::write(&path, &got).expect("write snapshot");
        return;
    }
    let want = std::fs::read_to_string(&path).unwrap_or_else(|_| {
        panic!(
            "no snapshot {}: run with UPDATE_SNAPSHOTS=1",
            path.display()
        )
    });
    assert!(
        got == want,
        "dashboard differs from {}:\n--- got ---\n{got}--- want ---\n{want}",
        path.display()
    );
}

/// Where `needle` first appears on screen.
fn find(buffer: &Buffer, needle: &str) -> (u16, u16) {
    text(buffer)
        .lines()
        .enumerate()
        .find_map(|(y, line)| {
            line.find(needle)
                .map(|i| (line[..i].chars().count() as u16, y as u16))
        })
        .unwrap_or_else(|| panic!("'{needle}' not on screen"))
}

#[test]
fn alarm_is_red_and_big() {
    let now = Instant::now();
    let session = session(
        |f| {
            f.alarm = true;
            f.tip_mm = 1.62;
            f.tip_bound_mm = 1.75;
            f.deflection.dx_mm = 1.2;
            f.deflection.dy_mm = 0.9;
            f.deflection.thx_rad = 0.0;
            f.deflection.thy_rad = 0.0;
            f.status = 1 << 20;
            f.forces_mn[4] = f32::NAN;
        },
        now,
    );
    let buffer = draw(&session, now);
    check("dashboard_alarm", &buffer);
    let (x, y) = find(&buffer, "tip 1.62 mm beyond 1.45 mm");
    assert_eq!(buffer[(x, y)].bg, Color::Red);
    let (x, y) = find(&buffer, "▄▀█ █   ▄▀█");
    assert_eq!(buffer[(x, y)].bg, Color::Red);
    find(&buffer, "pump_stale");
}

#[test]
fn safe_is_green_with_every_reading() {
    let now = Instant::now();
    let session = session(|_| {}, now);
    let buffer = draw(&session, now);
    check("dashboard_ok", &buffer);
    let (x, y) = find(&buffer, "tip 1.18 mm, at most 1.23 mm: within 1.45 mm");
    assert_eq!(buffer[(x, y)].bg, Color::Green);
    find(&buffer, "≤ 95 %     1.230 mm");
    find(
        &buffer,
        "firmware 0.1.0-test · calibration 0000004d · 6 actuators",
    );
    find(&buffer, "60 fps · frames 60 · lost 0");
}

#[test]
fn a_tip_inside_whose_bound_is_beyond_is_an_alarm_that_says_so() {
    let now = Instant::now();
    let session = session(
        |f| {
            f.alarm = true;
            f.tip_mm = 1.30;
            f.tip_bound_mm = 1.52;
        },
        now,
    );
    let buffer = draw(&session, now);
    let (x, y) = find(&buffer, "tip 1.30 mm, could be 1.52 mm: beyond 1.45 mm");
    assert_eq!(buffer[(x, y)].bg, Color::Red);
}

#[test]
fn disconnected_is_not_shown_as_safe() {
    let now = Instant::now();
    let mut session = session(|_| {}, now);
    let log = DeviceMessage::Log {
        t_us: 0,
        level: LogLevel::Warn,
        text: heapless::String::try_from("sensor 2 slow").expect("short"),
    };
    session.push(&frame(&log), now);
    session.cut(now);
    session.state.connection = Some(Connection::Disconnected("/dev/ttyACM0".into()));
    let buffer = draw(&session, now);
    check("dashboard_disconnected", &buffer);
    let (x, y) = find(&buffer, "disconnected from /dev/ttyACM0; retrying");
    assert_eq!(buffer[(x, y)].bg, Color::Yellow);
    find(&buffer, "warn    sensor 2 slow");
}

#[test]
fn any_terminal_size_draws() {
    let now = Instant::now();
    let session = session(|f| f.alarm = true, now);
    for (w, h) in [(1, 1), (12, 4), (40, 12), (80, 24), (240, 70)] {
        let mut terminal = Terminal::new(TestBackend::new(w, h)).expect("terminal");
        let view = View {
            now,
            elapsed: Duration::ZERO,
            recording: &[],
            notice: "",
        };
        terminal
            .draw(|f| render(f, &session.state, &view))
            .expect("draw");
    }
}
