//! The firmware's device loop on the host, against the virtual rig's
//! simulated sensors, mux and pump controller (issue 3).

use estimator_core::{
    Calibration, CalibrationError, Estimator, History, Reading, Settings, Status,
    calibration::CALIBRATION_VERSION, zeroing::AmbientZeroing,
};
use firmware::Cycle;
use protocol::{CalibrationSource, DeviceState, status::Fault};
use protocol::{Decoder, DeviceMessage, EstimateFrame, HostMessage, MAX_DEVICE_FRAME_LEN};
use system_tests::sample;
use virtual_rig::{MemoryPort, Rig, Script};

/// 100 µs between polls: far finer than the 5 ms conversions.
const STEP_US: u64 = 100;

fn calibration() -> Calibration<f64> {
    calfile::parse(&std::fs::read_to_string(sample("calibration.toml")).unwrap())
        .unwrap()
        .calibration()
        .clone()
}

fn rig(script: Script) -> Rig<6> {
    let cal = calibration();
    Rig::new(cal.clone(), &cal, script, |_| {}).unwrap()
}

fn send(port: &MemoryPort, message: &HostMessage) {
    let mut buf = [0u8; protocol::MAX_HOST_FRAME_LEN];
    port.send(protocol::encode(message, &mut buf).unwrap());
}

fn received(
    port: &MemoryPort,
    decoder: &mut Decoder<DeviceMessage, MAX_DEVICE_FRAME_LEN>,
) -> Vec<DeviceMessage> {
    let bytes = port.take();
    decoder
        .push(&bytes)
        .map(|m| m.expect("clean link"))
        .collect()
}

fn frames(messages: &[DeviceMessage]) -> Vec<EstimateFrame> {
    messages
        .iter()
        .filter_map(|m| match m {
            DeviceMessage::Estimate(f) => Some(f.clone()),
            _ => None,
        })
        .collect()
}

fn same(a: f32, b: f32) -> bool {
    a.to_bits() == b.to_bits() || (a.is_nan() && b.is_nan())
}

#[test]
fn frames_carry_exactly_what_the_core_estimates() {
    let mut rig = rig(Script::default());
    let (host, mut device_end) = MemoryPort::pair(1 << 20);
    send(&host, &HostMessage::StartStream);
    let cycles = rig.run(6_000_000, STEP_US, &mut device_end);
    let mut decoder = Decoder::new();
    let messages = received(&host, &mut decoder);
    assert!(
        matches!(
            messages.first(),
            Some(DeviceMessage::Hello(protocol::Hello { n_actuators: 6, .. }))
        ),
        "{:?}",
        messages.first()
    );
    let frames = frames(&messages);
    assert_eq!(
        frames.len(),
        cycles.len(),
        "one frame per cycle, none dropped"
    );
    // At least 180 frames a second of device time.
    let span_s = (frames.last().unwrap().t_us - frames[0].t_us) as f64 * 1e-6;
    let rate = (frames.len() - 1) as f64 / span_s;
    println!("{rate:.1} frames/s of device time, 400 kHz bus time included");
    assert!(rate >= 180.0, "{rate} frames/s");

    // The same readings through the core, with the same start-up zeroing.
    let cal = calibration();
    let mut core = Estimator::<f32>::new(cal.cast()).unwrap();
    let mut zeroing = AmbientZeroing::default();
    let mut history = History::default();
    let mut filter = estimator_core::Filter::default();
    let mut last_us = None;
    for (k, f) in frames.iter().enumerate() {
        assert_eq!(f.seq as usize, k);
        let mut r = Reading::default();
        r.volumes_ul[..6].copy_from_slice(&f.volumes_ul);
        r.pressures_kpa[..6].copy_from_slice(&f.pressures_kpa);
        if zeroing.push(core.calibration(), &r) {
            let ambient = zeroing.ambient_kpa(core.calibration());
            core.set_ambient_kpa(&ambient);
        }
        // The time since the cycle before: the branches' and the filter's.
        let elapsed_us = last_us.map_or(0, |t: u64| (f.t_us - t) as u32);
        last_us = Some(f.t_us);
        let mut e = history.step(&core, &Settings::default(), &r, elapsed_us);
        // Filtered as the device does, a device fault starting it again.
        if f.status >> 16 == 0 {
            filter.apply(&Settings::default(), elapsed_us, &mut e);
        } else {
            filter.reset();
        }
        assert_eq!(f.contact, e.contact, "frame {k}");
        assert_eq!(f.status & 0xFFFF, u32::from(e.status.bits()), "frame {k}");
        for (a, b) in f.forces_mn.iter().zip(&e.forces_mn) {
            assert!(same(*a, *b), "frame {k}: {a} vs {b}");
        }
        let w = [
            e.wrench.fx_mn,
            e.wrench.fy_mn,
            e.wrench.tx_nmm,
            e.wrench.ty_nmm,
        ];
        let fw = [
            f.wrench.fx_mn,
            f.wrench.fy_mn,
            f.wrench.tx_nmm,
            f.wrench.ty_nmm,
        ];
        let d = [
            e.deflection.dx_mm,
            e.deflection.dy_mm,
            e.deflection.thx_rad,
            e.deflection.thy_rad,
        ];
        let fd = [
            f.deflection.dx_mm,
            f.deflection.dy_mm,
            f.deflection.thx_rad,
            f.deflection.thy_rad,
        ];
        assert!(
            w.iter()
                .zip(fw)
                .chain(d.iter().zip(fd))
                .all(|(a, b)| same(*a, b)),
            "frame {k}"
        );
        assert!(same(f.tip_mm, e.tip_mm));
    }
}

#[test]
fn estimates_follow_the_robots_true_forces_and_deflection() {
    let mut rig = rig(Script::default());
    let (_host, mut port) = MemoryPort::pair(1 << 20);
    let cycles = rig.run(8_000_000, STEP_US, &mut port);
    let deployed: Vec<&Cycle> = cycles.iter().filter(|c| c.t_us > 3_500_000).collect();
    assert!(deployed.len() > 800);
    let (mut force, mut defl, mut n) = (0.0, 0.0, 0.0);
    for c in &deployed {
        assert!(c.faults.is_empty(), "{:?}", c.faults);
        assert_eq!(c.estimate.status, Status::empty());
        let t = rig.truth(c.t_us);
        for i in 0..6 {
            force += (f64::from(c.estimate.forces_mn[i]) - t.forces_mn[i]).abs();
        }
        defl += (f64::from(c.estimate.deflection.dx_mm) - t.deflection[0]).abs();
        n += 1.0;
    }
    let (force, defl) = (force / (6.0 * n), defl / n);
    println!("deployed: force MAE {force:.2} mN, dx MAE {defl:.4} mm over {n} cycles");
    // The sample set's budget: the trans/rot trials estimate within ~5 mN and ~0.005 mm.
    assert!(force < 8.0, "{force}");
    assert!(defl < 0.01, "{defl}");
}

#[test]
fn the_device_zeroes_a_change_of_weather_at_start() {
    // Every sensor reads 2 kPa above calibration: about 100 mN of phantom
    // force per actuator unless the device takes ambient while at rest.
    let mut rig = rig(Script {
        offset_kpa: 2.0,
        ..Script::default()
    });
    let (_host, mut port) = MemoryPort::pair(1 << 20);
    let cycles = rig.run(6_000_000, STEP_US, &mut port);
    let (mut force, mut n) = (0.0, 0.0);
    for c in cycles.iter().filter(|c| c.t_us > 3_500_000) {
        let t = rig.truth(c.t_us);
        for i in 0..6 {
            force += (f64::from(c.estimate.forces_mn[i]) - t.forces_mn[i]).abs();
        }
        n += 6.0;
    }
    let force = force / n;
    println!("with a 2 kPa offset, zeroed at start: force MAE {force:.2} mN");
    assert!(force < 8.0, "{force}");
}

#[test]
fn the_alarm_follows_the_tip_within_one_cycle_without_chatter() {
    let mut rig = rig(Script {
        rotation_deg: 6.0,
        ..Script::default()
    });
    let (_host, mut port) = MemoryPort::pair(1 << 20);
    let cycles = rig.run(20_000_000, STEP_US, &mut port);
    let (mut unsafe_cycles, mut raised_to_cleared, mut edges) = (0, 0, 0);
    let mut safe_run = 0;
    for w in cycles.windows(2) {
        let c = &w[1];
        let verdict = c.estimate.alarm || !c.faults.is_empty();
        if verdict {
            unsafe_cycles += 1;
            assert!(c.alarm, "cycle {}: unsafe but not raised", c.seq);
        }
        if c.estimate.tip_mm <= 1.40 && !verdict {
            safe_run += 1;
        } else {
            safe_run = 0;
        }
        if safe_run >= 20 {
            assert!(
                !c.alarm,
                "cycle {}: safe for 20 cycles but still raised",
                c.seq
            );
        }
        if w[0].alarm != c.alarm {
            edges += 1;
            if w[0].alarm {
                raised_to_cleared += 1;
            }
        }
    }
    assert!(unsafe_cycles > 50, "the script takes the tip past 1.45 mm");
    assert!(raised_to_cleared >= 2, "and back");
    // No chatter: every raised period lasts at least the clear hold.
    assert!(
        edges < cycles.len() / 20,
        "{edges} edges in {} cycles",
        cycles.len()
    );
    let last = cycles.last().unwrap();
    assert_eq!(rig.alarm_pin_high(), last.alarm);
    assert_eq!(rig.led_on(), last.alarm);
}

/// Runs a deployed rig, injects a fault, checks it is flagged and alarmed in
/// the next cycle, removes it and checks it clears.
fn fault_round_trip(fault: Fault, inject: impl Fn(&Rig<6>, bool)) {
    let mut rig = rig(Script {
        translation_mm: 0.0,
        rotation_deg: 0.0,
        ..Script::default()
    });
    let (_host, mut port) = MemoryPort::pair(1 << 20);
    let before = rig.run(4_000_000, STEP_US, &mut port);
    let settled = before.last().unwrap();
    assert!(
        settled.faults.is_empty() && !settled.alarm,
        "{:?} {}",
        settled.faults,
        settled.alarm
    );
    inject(&rig, true);
    let during = rig.run(200_000, STEP_US, &mut port);
    // Within one cycle of the fault's cause (the sensor's own timeout, or the
    // pump's staleness limit, counts from when the cause can be seen).
    let first = during
        .iter()
        .position(|c| c.faults.contains(fault))
        .expect("fault reported");
    assert!(during[first].alarm, "raised with the fault");
    assert!(
        during[first..]
            .iter()
            .all(|c| c.faults.contains(fault) && c.alarm)
    );
    inject(&rig, false);
    let after = rig.run(300_000, STEP_US, &mut port);
    let cleared = after
        .iter()
        .position(|c| !c.faults.contains(fault))
        .expect("fault clears");
    assert!(cleared <= 12, "cleared after {cleared} cycles");
    assert!(
        !after.last().unwrap().alarm,
        "alarm falls once the cause is gone"
    );
    let since_cause = |c: &Cycle| c.t_us - during[0].t_us;
    println!(
        "{fault:?}: reported {} µs after injection",
        since_cause(&during[first])
    );
}

#[test]
fn a_sensor_pulled_and_put_back() {
    fault_round_trip(Fault::SENSOR_MISSING, |rig, on| {
        rig.injector().sensor(2, |f| f.absent = on);
    });
}

#[test]
fn a_sensor_busy_past_its_timeout() {
    fault_round_trip(Fault::SENSOR_TIMEOUT, |rig, on| {
        rig.injector().sensor(4, |f| f.stuck_busy = on);
    });
}

#[test]
fn a_sensor_reporting_an_error() {
    fault_round_trip(Fault::SENSOR_ERROR, |rig, on| {
        rig.injector()
            .sensor(0, |f| f.error_bits = if on { 0x04 } else { 0 });
    });
    fault_round_trip(Fault::SENSOR_ERROR, |rig, on| {
        rig.injector().sensor(1, |f| f.unpowered = on);
    });
}

#[test]
fn a_silent_pump_controller_goes_stale() {
    fault_round_trip(Fault::PUMP_STALE, |rig, on| {
        rig.injector().pumps(|f| f.silent = on)
    });
}

#[test]
fn a_refusing_or_garbled_pump_controller() {
    fault_round_trip(Fault::PUMP_ERROR, |rig, on| {
        rig.injector().pumps(|f| f.refuse = on)
    });
    fault_round_trip(Fault::PUMP_ERROR, |rig, on| {
        rig.injector().pumps(|f| f.corrupt = on)
    });
}

#[test]
fn no_valid_calibration_is_never_safe() {
    let cal = calibration();
    let mut five = cal.clone();
    five.actuators.pop();
    let mut rig: Rig<6> = Rig::new(cal, &five, Script::default(), |_| {}).unwrap();
    let (host, mut port) = MemoryPort::pair(1 << 20);
    send(&host, &HostMessage::StartStream);
    let cycles = rig.run(4_000_000, STEP_US, &mut port);
    assert!(
        cycles
            .iter()
            .all(|c| c.faults.contains(Fault::NO_CALIBRATION) && c.alarm)
    );
    let messages = received(&host, &mut Decoder::new());
    let logged = messages.iter().any(|m| matches!(m, DeviceMessage::Log { text, .. } if text.contains("5 actuators, the rig has 6")));
    assert!(logged, "the refusal is logged");
    assert!(
        frames(&messages)
            .iter()
            .all(|f| f.alarm && f.tip_mm.is_nan())
    );
}

#[test]
fn an_ill_conditioned_stiffness_raises_the_alarm() {
    let truth = calibration();
    let mut weak = truth.clone();
    for a in weak.actuators.iter_mut().skip(3) {
        a.stiffness_n_per_mm = estimator_core::Curve::constant(400.0, 1e-7);
    }
    let mut rig: Rig<6> = Rig::new(truth, &weak, Script::default(), |_| {}).unwrap();
    let (_host, mut port) = MemoryPort::pair(1 << 20);
    let cycles = rig.run(4_000_000, STEP_US, &mut port);
    let last = cycles.last().unwrap();
    assert!(
        last.estimate.status.contains(Status::ILL_CONDITIONED),
        "{:?}",
        last.estimate.status
    );
    assert!(last.alarm);
}

#[test]
fn a_host_that_stops_reading_costs_frames_not_the_alarm() {
    let mut rig = rig(Script::default());
    // Room for about two frames: the host reads nothing.
    let (host, mut port) = MemoryPort::pair(300);
    send(&host, &HostMessage::StartStream);
    let cycles = rig.run(5_000_000, STEP_US, &mut port);
    assert!(rig.device().frames_dropped() as usize > cycles.len() / 2);
    // The alarm and the estimates go on regardless.
    let unsafe_before_deploy = cycles
        .iter()
        .filter(|c| c.t_us < 2_000_000)
        .all(|c| c.alarm);
    assert!(unsafe_before_deploy);
    assert!(cycles.iter().any(|c| !c.alarm));
    // When the host reads again, the frames carry the count and the gap.
    let mut bytes = host.take();
    let mut more = Vec::new();
    for _ in 0..200 {
        more.extend(rig.run(1_000, STEP_US, &mut port));
        bytes.extend(host.take());
    }
    // The first frame after the bytes the host dropped is cut: skip what fails.
    let messages: Vec<DeviceMessage> = Decoder::<DeviceMessage, MAX_DEVICE_FRAME_LEN>::new()
        .push(&bytes)
        .flatten()
        .collect();
    let f = frames(&messages);
    assert!(!f.is_empty() && !more.is_empty());
    // Frames queued before the queue filled carry an older count; the
    // newest carry the drops, and the sequence numbers show the gap.
    assert!(f.last().unwrap().frames_dropped > 0);
    assert!(
        f.windows(2).any(|w| w[1].seq > w[0].seq + 1),
        "a gap in seq"
    );
}

#[test]
fn calibration_upload_and_settings() {
    let cal = calibration();
    let mut rig = rig(Script::default());
    let (host, mut port) = MemoryPort::pair(1 << 20);
    // A new calibration: the same robot, another id.
    let mut new = cal.cast::<f32>();
    new.id = 0xC0FFEE;
    let blob = postcard::to_stdvec(&new).unwrap();
    for m in protocol::upload_messages(&blob).unwrap() {
        send(&host, &m);
    }
    // And a broken one: a stiffness that is negative.
    let mut bad = cal.cast::<f32>();
    bad.actuators[1].stiffness_n_per_mm = estimator_core::Curve::constant(400.0, -1.0);
    for m in protocol::upload_messages(&postcard::to_stdvec(&bad).unwrap()).unwrap() {
        send(&host, &m);
    }
    send(
        &host,
        &HostMessage::SetSettings(protocol::Settings {
            contact_threshold_mn: Some(0.0),
            lever_mm: 10.0,
            admissible_radius_mm: 1.2,
            clear_margin_mm: 0.1,
            alarm_z: 3.0,
            filter: true,
        }),
    );
    send(
        &host,
        &HostMessage::SetSettings(protocol::Settings {
            contact_threshold_mn: Some(f32::NAN),
            lever_mm: 10.0,
            admissible_radius_mm: 1.2,
            clear_margin_mm: 0.1,
            alarm_z: 3.0,
            filter: true,
        }),
    );
    send(&host, &HostMessage::Ping { nonce: 42 });
    rig.time().advance_us(1_000);
    rig.run(20_000, STEP_US, &mut port);
    let messages = received(&host, &mut Decoder::new());
    let replies: Vec<&DeviceMessage> = messages
        .iter()
        .filter(|m| !matches!(m, DeviceMessage::Estimate(_) | DeviceMessage::Fault { .. }))
        .collect();
    // At boot: who it is, and what it runs with (the compiled-in calibration).
    assert!(
        matches!(replies[0], DeviceMessage::Hello(h) if h.calibration_id == cal.id),
        "{replies:?}"
    );
    assert!(
        matches!(replies[1], DeviceMessage::State(s) if s.calibration_source == CalibrationSource::CompiledIn
            && s.reset_cause == protocol::ResetCause::PowerOn
            && *s == DeviceState { settings: Settings::default(), ..*s }),
        "{replies:?}"
    );
    assert!(
        matches!(replies[2], DeviceMessage::Log { text, t_us, .. } if text.contains("00c0ffee loaded") && *t_us > 0),
        "{replies:?}"
    );
    assert!(
        matches!(replies[3], DeviceMessage::CalibrationAck { id: 0xC0FFEE }),
        "{replies:?}"
    );
    assert!(
        matches!(replies[4], DeviceMessage::State(s) if s.calibration_id == 0xC0FFEE
            && s.calibration_source == CalibrationSource::Uploaded),
        "{replies:?}"
    );
    match replies[5] {
        DeviceMessage::CalibrationRefused {
            reason: protocol::RefuseReason::InvalidCalibration(why),
        } => {
            assert!(why.contains("actuator 2"), "{why}");
        }
        other => panic!("{other:?}"),
    }
    assert!(matches!(replies[6], DeviceMessage::SettingsAck));
    assert!(
        matches!(replies[7], DeviceMessage::State(s) if s.settings.lever_mm == 10.0),
        "the device reports the settings it now runs with: {replies:?}"
    );
    assert!(
        matches!(replies[8], DeviceMessage::SettingsRefused { detail } if detail.contains("contact threshold")),
        "{replies:?}"
    );
    assert!(matches!(replies[9], DeviceMessage::Pong { nonce: 42 }));
    let config = rig.device().config();
    assert_eq!(
        (
            config.settings.contact_threshold_mn,
            config.settings.lever_mm,
            config.settings.admissible_radius_mm,
            config.settings.clear_margin_mm
        ),
        (Some(0.0), 10.0, 1.2, 0.1),
        "the accepted settings in use, untouched by the refused ones"
    );
    assert_eq!(
        rig.device().calibration().unwrap().id,
        0xC0FFEE,
        "the bad one did not replace it"
    );
}

/// The device decodes a calibration into its own buffer, an actuator at a
/// time, and swaps it into its estimator: the same calibration as
/// postcard's derived decode, the same estimator as `Estimator::new`, and
/// every truncated blob refused with the estimator left as it was.
#[test]
fn the_in_place_decode_agrees_with_postcard_and_refuses_every_truncation() {
    use firmware::device::{CalibrationRefusal, load_calibration};
    let device = calibration().cast::<f32>();
    // The blob carries the hysteresis models: the device's step sees the host's.
    assert!(
        device
            .actuators
            .iter()
            .all(|a| a.hysteresis.model().is_some())
    );
    let blob = postcard::to_stdvec(&device).unwrap();
    let (mut staging, mut slot) = (Calibration::empty([f32::NAN; 2]), None);
    load_calibration(&blob, 6, &mut staging, &mut slot).unwrap();
    let derived: Calibration<f32> = postcard::from_bytes(&blob).unwrap();
    assert_eq!(slot.as_ref().unwrap().calibration(), &derived);
    assert_eq!(&derived, &device);

    // A second one swaps in, with its own ambient pressures.
    let mut other = device.clone();
    other.id = 7;
    other.actuators[0].ambient_kpa += 1.5;
    let other_blob = postcard::to_stdvec(&other).unwrap();
    load_calibration(&other_blob, 6, &mut staging, &mut slot).unwrap();
    let loaded = slot.as_ref().unwrap();
    let made = Estimator::new(other.clone()).unwrap();
    assert_eq!(loaded.calibration(), &other);
    for i in 0..6 {
        assert_eq!(
            loaded.raw_force_mn(i, 450.0, 120.0).to_bits(),
            made.raw_force_mn(i, 450.0, 120.0).to_bits()
        );
    }

    for len in 0..other_blob.len() {
        assert_eq!(
            load_calibration(&other_blob[..len], 6, &mut staging, &mut slot),
            Err(CalibrationRefusal::Decode),
            "{len} of {} bytes",
            other_blob.len()
        );
        assert_eq!(slot.as_ref().unwrap().calibration(), &other);
    }
    // A blob of another version is refused for its version, whatever follows.
    let mut older = other.clone();
    older.version = CALIBRATION_VERSION - 1;
    assert_eq!(
        load_calibration(
            &postcard::to_stdvec(&older).unwrap(),
            6,
            &mut staging,
            &mut slot
        ),
        Err(CalibrationRefusal::Invalid(CalibrationError::Version(
            CALIBRATION_VERSION - 1
        )))
    );
    assert_eq!(slot.as_ref().unwrap().calibration(), &other);
    assert_eq!(
        load_calibration(&blob, 5, &mut staging, &mut slot),
        Err(CalibrationRefusal::ActuatorCount {
            found: 6,
            expected: 5
        })
    );
    assert_eq!(slot.as_ref().unwrap().calibration(), &other);
}
