//! Every row of docs/faults.md, on the virtual rig: the fault injected as
//! the simulated part makes it, the status name the device reports within
//! the row's latency with the alarm raised, and the alarm down again within
//! 1 s of the fault's end (or, for a latched fault, after what the operator
//! does). `cargo test -p system-tests --test faults -- --nocapture` prints
//! the measured latencies.

use firmware::Cycle;
use protocol::{
    HostMessage,
    status::{status_names, status_word},
};
use system_tests::sample;
use virtual_rig::{MemoryPort, Rig, Script};

const STEP_US: u64 = 100;

/// One row: how to make the fault, what the log shows, how fast.
struct Row {
    what: &'static str,
    status: &'static str,
    latency_ms: u64,
    /// Starts (`true`) or ends the fault.
    inject: fn(&mut Rig<6>, bool),
    /// Ends by itself once its cause goes (else: latched, or no end).
    ends: bool,
}

fn rig() -> Rig<6> {
    let cal = calfile::parse(&std::fs::read_to_string(sample("calibration.toml")).unwrap())
        .unwrap()
        .calibration()
        .clone();
    // A robot that stays well inside the target: only faults raise the alarm.
    let script = Script {
        rotation_deg: 1.0,
        translation_mm: 0.1,
        ..Script::default()
    };
    Rig::new(cal.clone(), &cal, script, |_| {}).unwrap()
}

fn names(c: &Cycle) -> Vec<String> {
    status_names(status_word(c.estimate.status, c.faults))
        .map(|n| n.to_string())
        .collect()
}

const ROWS: [Row; 10] = [
    Row {
        what: "sensor3-missing",
        status: "sensor_missing",
        latency_ms: 12,
        ends: true,
        inject: |r, on| {
            r.injector().sensor(2, |f| f.absent = on);
        },
    },
    Row {
        what: "sensor3-error",
        status: "sensor_error",
        latency_ms: 12,
        ends: true,
        inject: |r, on| {
            r.injector()
                .sensor(2, |f| f.error_bits = if on { 0x04 } else { 0 });
        },
    },
    Row {
        what: "sensor3-busy",
        status: "sensor_timeout",
        latency_ms: 30,
        ends: true,
        inject: |r, on| {
            r.injector().sensor(2, |f| f.stuck_busy = on);
        },
    },
    Row {
        what: "mux-wrong",
        status: "mux_mismatch",
        latency_ms: 12,
        ends: true,
        inject: |r, on| r.injector().bus(|f| f.mux_wrong = on),
    },
    Row {
        what: "bus-stuck",
        status: "bus_stuck",
        latency_ms: 12,
        ends: true,
        inject: |r, on| r.injector().bus(|f| f.stuck = on),
    },
    Row {
        what: "sensor3-stuck",
        status: "sensor_stuck",
        latency_ms: 100,
        ends: true,
        inject: |r, on| {
            r.injector().sensor(2, |f| f.stuck = on);
        },
    },
    Row {
        what: "pump-silent",
        status: "pump_stale",
        latency_ms: 60,
        ends: true,
        inject: |r, on| r.injector().pumps(|f| f.silent = on),
    },
    Row {
        what: "pump-refuse",
        status: "pump_error",
        latency_ms: 60,
        ends: true,
        inject: |r, on| r.injector().pumps(|f| f.refuse = on),
    },
    Row {
        what: "pump-reset",
        status: "pump_reset",
        latency_ms: 100,
        ends: false,
        inject: |r, on| r.injector().pumps(|f| f.reset = on),
    },
    Row {
        what: "actuator5-leak",
        status: "pressure_implausible",
        latency_ms: 3_000,
        ends: true,
        inject: |r, on| r.leak(4, on),
    },
];

/// Runs until `done` holds for a cycle or `limit_us` passes; the cycle.
fn run_until(
    rig: &mut Rig<6>,
    port: &mut MemoryPort,
    limit_us: u64,
    done: impl Fn(&Cycle) -> bool,
) -> Option<Cycle> {
    let end = firmware::Clock::now_us(rig.time()) + limit_us;
    while firmware::Clock::now_us(rig.time()) < end {
        if let Some(c) = rig.poll(port)
            && done(&c)
        {
            return Some(c);
        }
        rig.time().advance_us(STEP_US);
    }
    None
}

#[test]
fn every_fault_is_named_within_its_latency_with_the_alarm_and_clears() {
    let mut table = Vec::new();
    for row in &ROWS {
        let mut rig = rig();
        let (host, mut port) = MemoryPort::pair(1 << 20);
        // Deployed, zeroed and safe first.
        let settled = run_until(&mut rig, &mut port, 8_000_000, |c| {
            !c.alarm && c.t_us > 4_000_000
        });
        assert!(
            settled.is_some(),
            "{}: the rig never settled safe",
            row.what
        );
        let at = firmware::Clock::now_us(rig.time());
        (row.inject)(&mut rig, true);
        let limit_us = row.latency_ms * 1_000;
        let seen = run_until(&mut rig, &mut port, limit_us + 1_000_000, |c| {
            names(c).iter().any(|n| n == row.status)
        })
        .unwrap_or_else(|| panic!("{}: {} never reported", row.what, row.status));
        let latency_us = seen.t_us - at;
        assert!(seen.alarm, "{}: reported without the alarm", row.what);
        assert!(
            latency_us <= limit_us,
            "{}: {} after {latency_us} µs",
            row.what,
            row.status
        );
        // Held for a while: the fault stays named and the alarm up.
        let held = run_until(&mut rig, &mut port, 200_000, |c| !c.alarm);
        assert!(
            held.is_none(),
            "{}: the alarm fell while the fault lasted",
            row.what
        );
        let ended = firmware::Clock::now_us(rig.time());
        (row.inject)(&mut rig, false);
        if !row.ends {
            // Latched: the operator re-references the pumps.
            let still = run_until(&mut rig, &mut port, 1_000_000, |c| !c.alarm);
            assert!(
                still.is_none(),
                "{}: a latched fault cleared by itself",
                row.what
            );
            rig.injector().pumps(|f| f.rereference = true);
            let mut buf = [0u8; protocol::MAX_HOST_FRAME_LEN];
            host.send(protocol::encode(&HostMessage::RereferencePumps, &mut buf).unwrap());
        }
        let down = run_until(&mut rig, &mut port, 3_000_000, |c| !c.alarm)
            .unwrap_or_else(|| panic!("{}: the alarm never fell after the fault", row.what));
        let clear_us = down.t_us - ended;
        if row.ends {
            assert!(
                clear_us <= 1_000_000,
                "{}: alarm down {clear_us} µs after the end",
                row.what
            );
        }
        table.push((row.what, row.status, latency_us, row.latency_ms, clear_us));
    }
    // The restart: the alarm from the first frame after it.
    let mut rig = rig();
    let (_host, mut port) = MemoryPort::pair(1 << 20);
    run_until(&mut rig, &mut port, 8_000_000, |c| {
        !c.alarm && c.t_us > 4_000_000
    })
    .unwrap();
    rig.reset_device();
    let first = run_until(&mut rig, &mut port, 100_000, |_| true).unwrap();
    assert!(first.alarm && first.seq == 0, "{first:?}");
    println!("| fault | status | latency | limit | alarm down after the end |");
    for (what, status, latency_us, limit_ms, clear_us) in table {
        println!(
            "| {what} | {status} | {:.1} ms | {limit_ms} ms | {:.0} ms |",
            latency_us as f64 / 1e3,
            clear_us as f64 / 1e3
        );
    }
    println!("| device-reset | (alarm) | first frame | first frame | — |");
}
