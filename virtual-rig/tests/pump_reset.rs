//! A restart of the simulated TMCM-6214 (`PumpFaults::reset`), seen by the
//! firmware's position poller over the simulated line, and by the whole
//! device loop.

use std::{
    cell::{Cell, RefCell},
    rc::Rc,
};

use estimator_core::{Calibration, Estimator};
use firmware::{
    Clock,
    tmcl::{PositionPoller, ResetCause, Tmcl, exchange_time_us},
};
use protocol::status::Fault;
use virtual_rig::{
    MemoryPort, Plant, Rig, Script, SimTime,
    pumps::{BAUD, PumpFaults, SimTmcm},
    rig::syringe,
};

/// Between polls: fine against a 1563 µs exchange.
const STEP_US: u64 = 20;
/// The device's default exchange timeout.
const TIMEOUT_US: u64 = 5_000;

fn estimator() -> Estimator<f64> {
    let path = concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/../data/sample/calibration.toml"
    );
    calfile::parse(&std::fs::read_to_string(path).unwrap()).unwrap()
}

fn calibration() -> Calibration<f64> {
    estimator().calibration().clone()
}

/// The poller on the simulated controller of the sample robot's six pumps.
struct Line {
    time: SimTime,
    plant: Rc<RefCell<Plant>>,
    faults: Rc<Cell<PumpFaults>>,
    tmcl: Tmcl<SimTmcm>,
    poller: PositionPoller<6>,
}

impl Line {
    fn new(script: Script) -> Self {
        let time = SimTime::default();
        let plant = Rc::new(RefCell::new(Plant::new(estimator(), script)));
        let faults = Rc::new(Cell::new(PumpFaults::default()));
        let tmcm = SimTmcm::new(
            time.clone(),
            plant.clone(),
            vec![syringe(); 6],
            faults.clone(),
        );
        Self {
            time,
            plant,
            faults,
            tmcl: Tmcl::new(tmcm, TIMEOUT_US),
            poller: PositionPoller::new(1, [0, 1, 2, 3, 4, 5]),
        }
    }

    fn now_us(&self) -> u64 {
        self.time.now_us()
    }

    fn step(&mut self) {
        let now = self.now_us();
        self.poller
            .step(&mut self.tmcl, now)
            .expect("a healthy line");
        self.time.advance_us(STEP_US);
    }

    fn run_us(&mut self, duration_us: u64) {
        let end = self.now_us() + duration_us;
        while self.now_us() < end {
            self.step();
        }
    }

    /// Runs until the poller latches a reset, at most `limit_us`; the time
    /// it took.
    fn until_reset(&mut self, limit_us: u64) -> Option<u64> {
        let start = self.now_us();
        while self.now_us() - start <= limit_us {
            if self.poller.pump_reset() {
                return Some(self.now_us() - start);
            }
            self.step();
        }
        None
    }

    fn set_reset(&self, on: bool) {
        let mut f = self.faults.get();
        f.reset = on;
        self.faults.set(f);
    }

    fn true_volume_ul(&self, pump: usize) -> f64 {
        let t_s = self.now_us() as f64 * 1e-6;
        self.plant.borrow().truth(t_s).volumes_ul[pump]
    }
}

#[test]
fn a_reset_at_rest_is_caught_by_the_marker_within_one_round() {
    // At rest every volume is 0: a restart leaves the positions as they were
    // and only the marker can tell.
    let mut line = Line::new(Script {
        rest_s: 60.0,
        ..Script::default()
    });
    line.run_us(50_000);
    assert!(line.poller.positions().iter().all(Option::is_some));
    let round_us = u64::from(PositionPoller::<6>::round_time_us(BAUD));
    let exchange_us = u64::from(exchange_time_us(BAUD));
    let mut worst_us = 0;
    // A restart at every phase of the round, each followed by a re-reference.
    for phase in 0..16 {
        line.run_us(phase * 797);
        line.set_reset(true);
        let latency_us = line.until_reset(60_000).expect("reset detected");
        worst_us = worst_us.max(latency_us);
        // The first marker check begun after the restart catches it: at
        // most a round and that check's own exchange, with a step's delay
        // on each of the eight.
        assert!(
            latency_us <= round_us + exchange_us + 8 * STEP_US,
            "phase {phase}: {latency_us} µs"
        );
        assert_eq!(
            line.poller.reset_cause(),
            Some(ResetCause::MarkerLost {
                expected: 0x4F54_0000 + phase as i32,
                read: 0
            })
        );
        // Latched, with every position unknown, however long it runs.
        line.run_us(200_000);
        assert!(line.poller.pump_reset());
        assert_eq!(line.poller.positions(), &[None; 6]);
        line.set_reset(false);
        line.poller.rereference();
        line.run_us(30_000);
        assert!(!line.poller.pump_reset());
        assert!(line.poller.positions().iter().all(Option::is_some));
    }
    println!("reset at rest: detected within {worst_us} µs (round {round_us} µs)");
}

#[test]
fn a_reset_while_inflated_is_caught_by_the_jump_at_the_next_read() {
    let mut line = Line::new(Script::default());
    // Deployed and still: the default script inflates from 1 s to 3 s.
    line.run_us(3_200_000);
    let before = line.poller.position(0).expect("pump 0 read");
    assert!(before.microsteps > 1_000_000, "{before:?}");
    let volume_ul = line.true_volume_ul(0);
    line.set_reset(true);
    let exchange_us = u64::from(exchange_time_us(BAUD));
    let latency_us = line.until_reset(60_000).expect("reset detected");
    // The next GAP begun after the restart: its exchange and the one that
    // was in flight.
    assert!(
        latency_us <= 2 * exchange_us + 2 * STEP_US,
        "{latency_us} µs"
    );
    assert!(matches!(
        line.poller.reset_cause(),
        Some(ResetCause::Jump { to: 0, .. })
    ));
    line.run_us(200_000);
    assert!(line.poller.pump_reset());
    assert_eq!(line.poller.positions(), &[None; 6]);
    // The fluid did not move: the controller counts from where it stood.
    assert_eq!(line.true_volume_ul(0), volume_ul);
    line.set_reset(false);
    line.poller.rereference();
    line.run_us(30_000);
    assert_eq!(line.poller.position(0).map(|p| p.microsteps), Some(0));
    println!("reset while inflated: detected within {latency_us} µs");
}

#[test]
fn the_device_raises_the_alarm_at_a_reset_and_keeps_it() {
    let cal = calibration();
    let mut rig: Rig<6> = Rig::new(cal.clone(), &cal, Script::default(), |_| {}).unwrap();
    let (_host, mut port) = MemoryPort::pair(1 << 20);
    let settled = rig.run(4_000_000, 100, &mut port);
    let last = settled.last().unwrap();
    assert!(last.faults.is_empty() && !last.alarm, "{:?}", last.faults);
    let injected_us = rig.time().now_us();
    rig.injector().pumps(|f| f.reset = true);
    let after = rig.run(300_000, 100, &mut port);
    let first = after
        .iter()
        .position(|c| c.faults.contains(Fault::PUMP_RESET))
        .expect("the reset is named");
    assert!(after[first].t_us - injected_us <= 20_000);
    assert!(after[first..].iter().all(|c| {
        c.faults.contains(Fault::PUMP_RESET | Fault::PUMP_STALE)
            && c.alarm
            && c.reading.volumes_ul[..6].iter().all(|v| v.is_nan())
    }));
}
