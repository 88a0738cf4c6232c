//! The monitor's session without a port: bytes in, state and messages out.

use std::time::{Duration, Instant};

use otosense::link::{Session, state::Connection};
use protocol::DeviceMessage;

use crate::fake::{estimate, estimates, frame, hello};

fn seqs(messages: &[DeviceMessage]) -> Vec<u32> {
    messages
        .iter()
        .filter_map(|m| match m {
            DeviceMessage::Estimate(f) => Some(f.seq),
            _ => None,
        })
        .collect()
}

#[test]
fn every_frame_comes_out_whatever_the_reads_cut() {
    let stream: Vec<u8> = [frame(&hello(1)), estimates(0..40)].concat();
    let now = Instant::now();
    for piece in [1, 2, 7, 64, 1000, stream.len()] {
        let mut session = Session::new();
        let mut messages = Vec::new();
        for chunk in stream.chunks(piece) {
            messages.extend(session.push(chunk, now));
        }
        assert_eq!(messages.len(), 41, "reads of {piece} bytes");
        assert_eq!(seqs(&messages), (0..40).collect::<Vec<_>>());
        assert_eq!(messages[1], DeviceMessage::Estimate(estimate(0)));
        let state = &session.state;
        assert_eq!(state.frames.received, 40);
        assert_eq!(state.frames.lost, 0);
        assert_eq!(state.link.corrupted_frames(), 0);
        assert_eq!(state.device.as_ref().map(|d| d.calibration_id), Some(77));
        assert_eq!(state.latest.as_ref().map(|f| f.seq), Some(39));
        // seq 9, 19, 29 and 39 alarm, each a separate rise.
        assert_eq!(state.frames.alarms, 4);
        assert_eq!(state.frames.alarm_frames, 4);
    }
}

#[test]
fn gaps_in_seq_are_lost_frames_and_a_step_back_is_a_restart() {
    let mut session = Session::new();
    let now = Instant::now();
    let stream = estimates([0, 1, 2, 5, 6, 10, 0, 1, 3]);
    let messages = session.push(&stream, now);
    assert_eq!(messages.len(), 9);
    let f = session.state.frames;
    assert_eq!(f.received, 9);
    // 3 and 4, 7 to 9, then after the restart 2.
    assert_eq!(f.lost, 2 + 3 + 1);
    assert_eq!(f.restarts, 1);
}

#[test]
fn garbage_and_damaged_frames_are_counted_and_skipped() {
    let mut damaged = frame(&DeviceMessage::Estimate(estimate(3)));
    damaged[20] ^= 0x10;
    assert_ne!(damaged[20], 0, "the flip must not make a terminator");
    let joined = frame(&DeviceMessage::Estimate(estimate(5)));
    let stream: Vec<u8> = [
        estimates([0, 1]),
        vec![0x55, 0x66, 0x77, 0x00], // noise ending in a zero: one bad frame
        estimates([2]),
        damaged.clone(), // a flipped bit: CRC
        estimates([4]),
        vec![0xAA, 0xBB], // noise with no zero joins the next frame, which is lost
        joined.clone(),
        estimates([6]),
        vec![0x00, 0x00], // empty frames are nothing
    ]
    .concat();
    let mut session = Session::new();
    let messages = session.push(&stream, Instant::now());
    assert_eq!(seqs(&messages), vec![0, 1, 2, 4, 6]);
    let state = &session.state;
    assert_eq!(state.link.corrupted_frames(), 3);
    let bytes = 3 + (damaged.len() - 1) + 2 + (joined.len() - 1);
    assert_eq!(state.link.corrupted_bytes, bytes as u64);
    assert_eq!(
        state.frames.lost, 2,
        "3 and 5 are missing from the sequence"
    );
    assert_eq!(state.link.decoder.frames_ok, 5);
}

#[test]
fn a_frame_cut_by_a_disconnection_is_not_joined_to_the_next() {
    let whole = frame(&DeviceMessage::Estimate(estimate(1)));
    let mut session = Session::new();
    let now = Instant::now();
    session.push(&estimates([0]), now);
    session.push(&whole[..30], now);
    session.cut(now);
    let after = session.push(&estimates([2, 3]), now);
    assert_eq!(seqs(&after), vec![2, 3]);
    assert_eq!(session.state.link.corrupted_frames(), 1);
    assert_eq!(session.state.link.corrupted_bytes, 30);
    assert_eq!(session.state.frames.lost, 1);
}

#[test]
fn frame_rate_counts_the_last_second_and_old_data_is_not_current() {
    let mut session = Session::new();
    let t0 = Instant::now();
    for seq in 0..200 {
        let at = t0 + Duration::from_millis(5 * u64::from(seq));
        session.push(&estimates([seq]), at);
    }
    let last = t0 + Duration::from_millis(995);
    let state = &session.state;
    assert_eq!(state.frame_rate(last), 200.0);
    assert_eq!(state.frame_rate(last + Duration::from_millis(500)), 100.0);
    assert_eq!(state.frame_rate(last + Duration::from_secs(2)), 0.0);
    assert!(state.current(last + Duration::from_millis(100)).is_some());
    assert!(state.current(last + Duration::from_millis(600)).is_none());
    // Trail of tip positions: its length is the frame's tip.
    let [x, y] = *state.trail.back().expect("trail");
    assert!((x.hypot(y) - estimate(199).tip_mm).abs() < 1e-4);
    let mut gone = session.state.clone();
    gone.connection = Some(Connection::Disconnected("/dev/x".into()));
    assert!(
        gone.current(last).is_none(),
        "disconnected is never current"
    );
}

#[test]
fn faults_and_log_lines_are_kept() {
    let mut session = Session::new();
    let now = Instant::now();
    let fault = DeviceMessage::Fault {
        t_us: 5,
        raised: 1 << 20,
        cleared: 0,
        status: (1 << 20) | (1 << 16),
    };
    let mut faulty = estimate(0);
    faulty.status = 1;
    let log = DeviceMessage::Log {
        t_us: 6,
        level: protocol::LogLevel::Warn,
        text: protocol::heapless::String::try_from("pump\u{1b}[2J slow").expect("short"),
    };
    let stream = [
        frame(&fault),
        frame(&DeviceMessage::Estimate(faulty)),
        frame(&log),
    ]
    .concat();
    session.push(&stream, now);
    let word = session.state.status_word();
    assert_eq!(word, 1 | (1 << 16) | (1 << 20));
    assert_eq!(
        otosense::screen::display::status_text(word),
        "sensor_fault;sensor_missing;pump_stale"
    );
    // A terminal must never see the device's escape sequences.
    let line = session.state.log.back().map(|l| l.1.as_str());
    assert_eq!(line, Some("pump\u{fffd}[2J slow"));
    assert!(
        session
            .state
            .summary(2.0)
            .starts_with("1 frames, 0 lost, 0 corrupted (0 bytes)")
    );
}
