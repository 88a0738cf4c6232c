//! Byte-level tests of the MPRLS driver against embedded-hal-mock.

use core::cell::Cell;
use core::task::Poll;

use embedded_hal::i2c::{Error as _, ErrorKind, NoAcknowledgeSource};
use embedded_hal_mock::eh1::i2c::{Mock, Transaction};
use firmware::Clock;
use firmware::mprls::{
    COUNTS_MAX, COUNTS_MIN, Conversion, DEFAULT_ADDRESS, Error, Mprls, PRESSURE_MAX_KPA, Sample,
    Status, Timing, counts_to_kpa,
};

const ADDR: u8 = 0x18;
const NACK: ErrorKind = ErrorKind::NoAcknowledge(NoAcknowledgeSource::Address);

/// A clock the test moves by hand.
struct FakeClock(Cell<u64>);

impl FakeClock {
    fn at(us: u64) -> Self {
        Self(Cell::new(us))
    }
    fn set(&self, us: u64) {
        self.0.set(us);
    }
}

impl Clock for FakeClock {
    fn now_us(&self) -> u64 {
        self.0.get()
    }
}

fn start() -> Transaction {
    Transaction::write(ADDR, vec![0xAA, 0x00, 0x00])
}

fn data(bytes: [u8; 4]) -> Transaction {
    Transaction::read(ADDR, bytes.to_vec())
}

/// Runs `f` on a driver whose bus expects exactly `expected`, then checks
/// that every expected transaction happened.
fn with_sensor<R>(expected: &[Transaction], f: impl FnOnce(&mut Mprls<Mock>) -> R) -> R {
    let mut sensor = Mprls::new(Mock::new(expected), DEFAULT_ADDRESS);
    let result = f(&mut sensor);
    sensor.release().done();
    result
}

fn assert_kpa(actual: f32, expected: f32) {
    assert!(
        (actual - expected).abs() < 1e-3,
        "{actual} kPa, expected {expected} kPa"
    );
}

#[test]
fn default_address_is_0x18() {
    assert_eq!(DEFAULT_ADDRESS, 0x18);
    let sensor = Mprls::new(Mock::new(&[]), DEFAULT_ADDRESS);
    assert_eq!(sensor.address(), 0x18);
    sensor.release().done();
}

#[test]
fn start_conversion_writes_aa_00_00() {
    with_sensor(&[start()], |s| s.start_conversion()).unwrap();
}

#[test]
fn other_address_is_used_on_the_bus() {
    let mut sensor = Mprls::new(
        Mock::new(&[
            Transaction::write(0x28, vec![0xAA, 0, 0]),
            Transaction::read(0x28, vec![0x40]),
        ]),
        0x28,
    );
    sensor.start_conversion().unwrap();
    assert_eq!(sensor.read_status().unwrap(), Status(0x40));
    sensor.release().done();
}

#[test]
fn read_status_reads_one_byte_and_keeps_faults_in_it() {
    let expected = [
        Transaction::read(ADDR, vec![0x40]),
        Transaction::read(ADDR, vec![0x60]),
        Transaction::read(ADDR, vec![0x00]),
    ];
    let statuses = with_sensor(&expected, |s| {
        [
            s.read_status().unwrap(),
            s.read_status().unwrap(),
            s.read_status().unwrap(),
        ]
    });
    assert_eq!(statuses, [Status(0x40), Status(0x60), Status(0x00)]);
}

#[test]
fn read_at_0_psi() {
    let sample = with_sensor(&[data([0x40, 0x19, 0x99, 0x9A])], |s| s.read()).unwrap();
    assert_eq!(sample.counts, 1_677_722);
    assert_eq!(sample.counts, COUNTS_MIN);
    assert_kpa(sample.pressure_kpa, 0.0);
}

#[test]
fn read_at_25_psi() {
    let sample = with_sensor(&[data([0x40, 0xE6, 0x66, 0x66])], |s| s.read()).unwrap();
    assert_eq!(sample.counts, 15_099_494);
    assert_eq!(sample.counts, COUNTS_MAX);
    assert_kpa(sample.pressure_kpa, 172.369);
}

#[test]
fn read_at_midscale() {
    // 0x800000 is exactly halfway between 0x19999A and 0xE66666.
    let sample = with_sensor(&[data([0x40, 0x80, 0x00, 0x00])], |s| s.read()).unwrap();
    assert_eq!(sample.counts, 8_388_608);
    assert_kpa(sample.pressure_kpa, 86.1845);
}

#[test]
fn transfer_function_a_by_hand() {
    // (counts - 1677722) * 172.369 / 13421772
    assert_eq!(counts_to_kpa(COUNTS_MIN), 0.0);
    assert_kpa(counts_to_kpa(COUNTS_MAX), PRESSURE_MAX_KPA);
    assert_kpa(PRESSURE_MAX_KPA, 25.0 * 6.894_757);
    assert_kpa(counts_to_kpa(0x80_0000), 86.1845);
    assert_kpa(counts_to_kpa(10_000_000), 106.878_79);
    // One count is 12.8 Pa.
    assert_kpa(counts_to_kpa(COUNTS_MIN + 1), 0.000_012_84);
    // Outside the 10–90 % band the line goes on; the caller decides.
    assert_kpa(counts_to_kpa(0), -21.546_131);
    assert_kpa(counts_to_kpa(0xFF_FFFF), 193.915_12);
}

#[test]
fn each_status_bit_is_its_own_error() {
    let cases = [
        (0x00, Error::NotPowered(Status(0x00))),
        (0x60, Error::Busy(Status(0x60))),
        (0x44, Error::MemoryIntegrity(Status(0x44))),
        (0x41, Error::MathSaturation(Status(0x41))),
    ];
    for (status, expected) in cases {
        let result = with_sensor(&[data([status, 0x80, 0x00, 0x00])], |s| s.read());
        assert_eq!(result, Err(expected), "status {status:#04x}");
    }
}

#[test]
fn combined_faults_name_the_worst_and_carry_every_bit() {
    let cases = [
        // Not powered outranks all.
        (0x25, Error::NotPowered(Status(0x25))),
        // Memory integrity outranks busy and saturation.
        (0x65, Error::MemoryIntegrity(Status(0x65))),
        // Busy outranks saturation.
        (0x61, Error::Busy(Status(0x61))),
    ];
    for (status, expected) in cases {
        let result = with_sensor(&[data([status, 0x12, 0x34, 0x56])], |s| s.read());
        assert_eq!(result, Err(expected), "status {status:#04x}");
    }
}

#[test]
fn status_check_matches_the_healthy_mask_for_every_byte() {
    for byte in 0..=u8::MAX {
        let result = Status(byte).check::<()>();
        assert_eq!(
            result.is_ok(),
            byte & 0b0110_0101 == 0x40,
            "status {byte:#04x}"
        );
        if let Err(e) = result {
            let carried = match e {
                Error::NotPowered(s)
                | Error::MemoryIntegrity(s)
                | Error::Busy(s)
                | Error::MathSaturation(s) => s,
                other => panic!("status {byte:#04x} gave {other:?}"),
            };
            assert_eq!(carried, Status(byte));
        }
    }
}

#[test]
fn reserved_status_bits_do_not_fail_a_sample() {
    // Bits 7, 4, 3, 1 carry no meaning in the datasheet; the healthy mask
    // ignores them.
    let sample = with_sensor(&[data([0x40 | 0x9A, 0x80, 0x00, 0x00])], |s| s.read()).unwrap();
    assert_eq!(sample.counts, 0x80_0000);
}

#[test]
fn nack_on_start_is_an_i2c_error() {
    let result = with_sensor(&[start().with_error(NACK)], |s| s.start_conversion());
    assert_eq!(result, Err(Error::I2c(NACK)));
    let Err(Error::I2c(e)) = result else {
        unreachable!()
    };
    assert!(matches!(e.kind(), ErrorKind::NoAcknowledge(_)));
}

#[test]
fn nack_on_read_is_an_i2c_error() {
    let result = with_sensor(&[data([0; 4]).with_error(NACK)], |s| s.read());
    assert_eq!(result, Err(Error::I2c(NACK)));
}

#[test]
fn nack_on_status_read_is_an_i2c_error() {
    let result = with_sensor(&[Transaction::read(ADDR, vec![0]).with_error(NACK)], |s| {
        s.read_status()
    });
    assert_eq!(result, Err(Error::I2c(NACK)));
}

#[test]
fn other_bus_errors_pass_through() {
    let result = with_sensor(
        &[data([0; 4]).with_error(ErrorKind::ArbitrationLoss)],
        |s| s.read(),
    );
    assert_eq!(result, Err(Error::I2c(ErrorKind::ArbitrationLoss)));
}

#[test]
fn probe_finds_a_present_sensor_with_its_status() {
    let found = with_sensor(&[Transaction::read(ADDR, vec![0x40])], |s| s.probe());
    assert_eq!(found, Ok(Some(Status(0x40))));
    // An answering but faulty sensor is present; the fault is in the status.
    let found = with_sensor(&[Transaction::read(ADDR, vec![0x44])], |s| s.probe());
    assert_eq!(found, Ok(Some(Status(0x44))));
}

#[test]
fn probe_reads_a_nack_as_absent() {
    let found = with_sensor(&[Transaction::read(ADDR, vec![0]).with_error(NACK)], |s| {
        s.probe()
    });
    assert_eq!(found, Ok(None));
    let data_nack = ErrorKind::NoAcknowledge(NoAcknowledgeSource::Unknown);
    let found = with_sensor(
        &[Transaction::read(ADDR, vec![0]).with_error(data_nack)],
        |s| s.probe(),
    );
    assert_eq!(found, Ok(None));
}

#[test]
fn probe_reports_other_bus_errors() {
    let found = with_sensor(
        &[Transaction::read(ADDR, vec![0]).with_error(ErrorKind::Bus)],
        |s| s.probe(),
    );
    assert_eq!(found, Err(ErrorKind::Bus));
}

fn midscale() -> Sample {
    Sample {
        counts: 0x80_0000,
        pressure_kpa: counts_to_kpa(0x80_0000),
    }
}

#[test]
fn conversion_by_elapsed_time_reads_once_after_5_ms() {
    let clock = FakeClock::at(1_000);
    let expected = [start(), data([0x40, 0x80, 0x00, 0x00])];
    let polls = with_sensor(&expected, |s| {
        let conv = Conversion::start(s, &clock, Timing::default()).unwrap();
        assert_eq!(conv.started_us(), 1_000);
        // No bus traffic before 5 ms: the mock would fail on any.
        clock.set(3_000);
        let early = conv.poll(s, &clock, None);
        clock.set(5_999);
        let almost = conv.poll(s, &clock, None);
        clock.set(6_000);
        let ready = conv.poll(s, &clock, None);
        [early, almost, ready]
    });
    assert_eq!(
        polls,
        [Poll::Pending, Poll::Pending, Poll::Ready(Ok(midscale()))]
    );
}

#[test]
fn conversion_by_eoc_pin_reads_when_the_pin_rises() {
    let clock = FakeClock::at(0);
    let expected = [start(), data([0x40, 0x80, 0x00, 0x00])];
    let polls = with_sensor(&expected, |s| {
        let conv = Conversion::start(s, &clock, Timing::default()).unwrap();
        // The pin, not the 5 ms, decides: low after 6 ms is still pending…
        clock.set(6_000);
        let low = conv.poll(s, &clock, Some(false));
        // …and high reads.
        clock.set(6_100);
        let high = conv.poll(s, &clock, Some(true));
        [low, high]
    });
    assert_eq!(polls, [Poll::Pending, Poll::Ready(Ok(midscale()))]);
}

#[test]
fn conversion_with_eoc_can_finish_before_5_ms() {
    let clock = FakeClock::at(0);
    let expected = [start(), data([0x40, 0x19, 0x99, 0x9A])];
    let poll = with_sensor(&expected, |s| {
        let conv = Conversion::start(s, &clock, Timing::default()).unwrap();
        clock.set(2_000);
        conv.poll(s, &clock, Some(true))
    });
    assert!(matches!(
        poll,
        Poll::Ready(Ok(Sample {
            counts: COUNTS_MIN,
            ..
        }))
    ));
}

#[test]
fn conversion_eoc_low_past_deadline_times_out_without_bus_traffic() {
    let clock = FakeClock::at(500);
    let poll = with_sensor(&[start()], |s| {
        let conv = Conversion::start(s, &clock, Timing::default()).unwrap();
        clock.set(10_499);
        assert_eq!(conv.poll(s, &clock, Some(false)), Poll::Pending);
        clock.set(10_500);
        conv.poll(s, &clock, Some(false))
    });
    assert_eq!(poll, Poll::Ready(Err(Error::Timeout)));
}

#[test]
fn conversion_busy_status_is_pending_then_timeout() {
    let clock = FakeClock::at(0);
    let expected = [
        start(),
        data([0x60, 0x00, 0x00, 0x00]),
        data([0x60, 0x00, 0x00, 0x00]),
    ];
    let polls = with_sensor(&expected, |s| {
        let conv = Conversion::start(s, &clock, Timing::default()).unwrap();
        clock.set(5_000);
        let busy = conv.poll(s, &clock, None);
        clock.set(10_000);
        let late = conv.poll(s, &clock, None);
        [busy, late]
    });
    assert_eq!(polls, [Poll::Pending, Poll::Ready(Err(Error::Timeout))]);
}

#[test]
fn conversion_busy_then_ready_on_a_later_poll() {
    let clock = FakeClock::at(0);
    let expected = [
        start(),
        data([0x60, 0x00, 0x00, 0x00]),
        data([0x40, 0x80, 0x00, 0x00]),
    ];
    let polls = with_sensor(&expected, |s| {
        let conv = Conversion::start(s, &clock, Timing::default()).unwrap();
        clock.set(5_000);
        let busy = conv.poll(s, &clock, None);
        clock.set(5_500);
        let ready = conv.poll(s, &clock, None);
        [busy, ready]
    });
    assert_eq!(polls, [Poll::Pending, Poll::Ready(Ok(midscale()))]);
}

#[test]
fn conversion_read_late_but_valid_is_a_sample() {
    // A loop that polls late still gets the sample if the sensor has it.
    let clock = FakeClock::at(0);
    let expected = [start(), data([0x40, 0x80, 0x00, 0x00])];
    let poll = with_sensor(&expected, |s| {
        let conv = Conversion::start(s, &clock, Timing::default()).unwrap();
        clock.set(50_000);
        conv.poll(s, &clock, None)
    });
    assert_eq!(poll, Poll::Ready(Ok(midscale())));
}

#[test]
fn conversion_faults_come_back_at_once() {
    let clock = FakeClock::at(0);
    let expected = [start(), data([0x44, 0x80, 0x00, 0x00])];
    let poll = with_sensor(&expected, |s| {
        let conv = Conversion::start(s, &clock, Timing::default()).unwrap();
        clock.set(5_000);
        conv.poll(s, &clock, None)
    });
    assert_eq!(poll, Poll::Ready(Err(Error::MemoryIntegrity(Status(0x44)))));
}

#[test]
fn conversion_read_nack_is_an_i2c_error() {
    let clock = FakeClock::at(0);
    let expected = [start(), data([0; 4]).with_error(NACK)];
    let poll = with_sensor(&expected, |s| {
        let conv = Conversion::start(s, &clock, Timing::default()).unwrap();
        clock.set(5_000);
        conv.poll(s, &clock, None)
    });
    assert_eq!(poll, Poll::Ready(Err(Error::I2c(NACK))));
}

#[test]
fn conversion_start_nack_is_an_i2c_error() {
    let clock = FakeClock::at(0);
    let result = with_sensor(&[start().with_error(NACK)], |s| {
        Conversion::start(s, &clock, Timing::default())
    });
    assert_eq!(result, Err(Error::I2c(NACK)));
}

#[test]
fn conversion_timing_is_configurable() {
    let timing = Timing {
        ready_after_us: 2_000,
        timeout_us: 3_000,
    };
    assert_eq!(
        Timing::default(),
        Timing {
            ready_after_us: 5_000,
            timeout_us: 10_000
        }
    );
    let clock = FakeClock::at(0);
    let expected = [start(), data([0x60, 0, 0, 0]), data([0x60, 0, 0, 0])];
    let polls = with_sensor(&expected, |s| {
        let conv = Conversion::start(s, &clock, timing).unwrap();
        clock.set(1_999);
        let early = conv.poll(s, &clock, None);
        clock.set(2_000);
        let busy = conv.poll(s, &clock, None);
        clock.set(3_000);
        let late = conv.poll(s, &clock, None);
        [early, busy, late]
    });
    assert_eq!(
        polls,
        [
            Poll::Pending,
            Poll::Pending,
            Poll::Ready(Err(Error::Timeout))
        ]
    );
}
