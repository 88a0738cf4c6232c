//! The checked TCA9548A driver byte by byte: the select and read-back
//! before every transaction, mismatches, stuck-bus recovery and its
//! back-off, and the start-up scan, over a mock that fails the way the
//! Teensy's LPI2C controller does.

use std::{cell::Cell, collections::VecDeque, rc::Rc};

use embedded_hal::i2c::{Error as _, ErrorKind, ErrorType, I2c, NoAcknowledgeSource, Operation};
use embedded_hal_mock::eh1::i2c::{Mock, Transaction};
use firmware::{
    lpi2c::Lpi2cError,
    mprls::{self, DEFAULT_ADDRESS, Mprls},
    mux::{
        Diagnose, Diagnosis, Error, RECOVERY_WAIT_MAX, RecoverableBus, ScanError, Tca9548a,
        find_sensors,
    },
};

const MUX: u8 = 0x70;
const ADDR: u8 = DEFAULT_ADDRESS;

/// What the mock is told to fail with, standing for the controller's status.
const NACK: ErrorKind = ErrorKind::NoAcknowledge(NoAcknowledgeSource::Address);
const STUCK: ErrorKind = ErrorKind::Bus;
const LOST: ErrorKind = ErrorKind::ArbitrationLoss;

/// The MSR the LPI2C reports for each: a NACK with the bus still busy, a
/// pin-low timeout with the bus busy, arbitration lost.
const NACK_MSR: Lpi2cError = Lpi2cError(Lpi2cError::NACK_DETECTED | Lpi2cError::BUS_BUSY);
const STUCK_MSR: Lpi2cError = Lpi2cError(Lpi2cError::PIN_LOW_TIMEOUT | Lpi2cError::BUS_BUSY);
const LOST_MSR: Lpi2cError = Lpi2cError(Lpi2cError::ARBITRATION_LOST | Lpi2cError::BUS_BUSY);

fn msr(kind: ErrorKind) -> Lpi2cError {
    match kind {
        NACK => NACK_MSR,
        STUCK => STUCK_MSR,
        LOST => LOST_MSR,
        other => panic!("no MSR for {other:?} in these tests"),
    }
}

/// The mock as the board's bus: LPI2C errors, and recoveries that succeed
/// or fail as scripted, counted where the test can see them.
struct Lpi2c {
    mock: Mock,
    recoveries: VecDeque<bool>,
    recovered: Rc<Cell<u32>>,
}

impl ErrorType for Lpi2c {
    type Error = Lpi2cError;
}

impl I2c for Lpi2c {
    fn transaction(
        &mut self,
        address: u8,
        operations: &mut [Operation<'_>],
    ) -> Result<(), Lpi2cError> {
        self.mock.transaction(address, operations).map_err(msr)
    }

    fn read(&mut self, address: u8, read: &mut [u8]) -> Result<(), Lpi2cError> {
        self.mock.read(address, read).map_err(msr)
    }

    fn write(&mut self, address: u8, write: &[u8]) -> Result<(), Lpi2cError> {
        self.mock.write(address, write).map_err(msr)
    }

    fn write_read(&mut self, address: u8, write: &[u8], read: &mut [u8]) -> Result<(), Lpi2cError> {
        self.mock.write_read(address, write, read).map_err(msr)
    }
}

impl RecoverableBus for Lpi2c {
    fn recover(&mut self) -> bool {
        self.recovered.set(self.recovered.get() + 1);
        self.recoveries
            .pop_front()
            .expect("recover() called more often than the test scripted")
    }
}

/// A mux at 0x70 over a bus expecting exactly `expected`, whose recoveries
/// go as `recoveries` says; and the count of recoveries.
fn mux(expected: &[Transaction], recoveries: &[bool]) -> (Tca9548a<Lpi2c>, Rc<Cell<u32>>) {
    let recovered = Rc::new(Cell::new(0));
    let bus = Lpi2c {
        mock: Mock::new(expected),
        recoveries: recoveries.iter().copied().collect(),
        recovered: recovered.clone(),
    };
    (Tca9548a::new(bus, MUX), recovered)
}

/// Every expected transaction and recovery happened.
fn done(mux: Tca9548a<Lpi2c>) {
    let mut bus = mux.release();
    assert!(
        bus.recoveries.is_empty(),
        "recoveries left: {:?}",
        bus.recoveries
    );
    bus.mock.done();
}

fn select(channel: u8) -> Transaction {
    Transaction::write(MUX, vec![1 << channel])
}

fn read_back(mask: u8) -> Transaction {
    Transaction::read(MUX, vec![mask])
}

/// Select and a read-back that agrees.
fn confirmed(channel: u8) -> [Transaction; 2] {
    [select(channel), read_back(1 << channel)]
}

fn start() -> Transaction {
    Transaction::write(ADDR, vec![0xAA, 0x00, 0x00])
}

fn data(bytes: [u8; 4]) -> Transaction {
    Transaction::read(ADDR, bytes.to_vec())
}

fn status() -> Transaction {
    Transaction::read(ADDR, vec![0x40])
}

type Sensor<'a> = Mprls<firmware::mux::Channel<'a, Lpi2c>>;

fn sensor(mux: &Tca9548a<Lpi2c>, channel: u8) -> Sensor<'_> {
    Mprls::new(mux.channel(channel).unwrap(), ADDR)
}

#[test]
fn every_transaction_selects_and_reads_back_first() {
    let expected = [
        confirmed(2).as_slice(),
        &[start()],
        // The same channel again: selected and read back again.
        &confirmed(2),
        &[data([0x40, 0x80, 0x00, 0x00])],
    ]
    .concat();
    let (mux, _) = mux(&expected, &[]);
    {
        let mut s = sensor(&mux, 2);
        s.start_conversion().unwrap();
        assert_eq!(s.read().unwrap().counts, 0x80_0000);
    }
    done(mux);
}

#[test]
fn read_then_restart_costs_two_checked_selects_per_sensor() {
    // The device loop's order: each sensor is read, then restarted.
    let expected = [
        confirmed(0).as_slice(),
        &[data([0x40, 0x19, 0x99, 0x9A])],
        &confirmed(0),
        &[start()],
        &confirmed(1),
        &[data([0x40, 0xE6, 0x66, 0x66])],
        &confirmed(1),
        &[start()],
    ]
    .concat();
    let (mux, _) = mux(&expected, &[]);
    {
        let mut sensors: [Sensor; 2] = mux.channels().map(|c| Mprls::new(c, ADDR));
        let counts: Vec<u32> = sensors
            .iter_mut()
            .map(|s| {
                let counts = s.read().unwrap().counts;
                s.start_conversion().unwrap();
                counts
            })
            .collect();
        assert_eq!(counts, [mprls::COUNTS_MIN, mprls::COUNTS_MAX]);
    }
    done(mux);
}

#[test]
fn a_read_back_that_differs_is_a_mismatch_and_the_sensor_is_not_touched() {
    // The mux went to channel 4 when 3 was asked for: the mock has no
    // sensor transaction, so reading one would fail the test.
    let (mux, _) = mux(&[select(3), read_back(0x10)], &[]);
    {
        let err = sensor(&mux, 3).read().unwrap_err();
        let mprls::Error::I2c(e) = err else {
            panic!("{err:?}");
        };
        assert_eq!(
            e,
            Error::Mismatch {
                wanted: 0x08,
                read: 0x10
            }
        );
        assert_eq!(e.diagnosis(), Diagnosis::MuxMismatch);
        assert_eq!(e.kind(), ErrorKind::Other);
    }
    done(mux);
}

#[test]
fn a_mux_with_nothing_selected_is_a_mismatch() {
    // After a power glitch or a RESET pulse the register reads 0.
    let (mux, _) = mux(&[select(0), read_back(0x00)], &[]);
    assert_eq!(
        sensor(&mux, 0).start_conversion(),
        Err(mprls::Error::I2c(Error::Mismatch {
            wanted: 0x01,
            read: 0x00
        }))
    );
    done(mux);
}

#[test]
fn nothing_is_cached_after_an_error() {
    let expected = [
        // A mismatch…
        select(5),
        read_back(0x40),
        // …a NACK of the select…
        select(5).with_error(NACK),
        // …a NACK of the read-back…
        select(5),
        read_back(0).with_error(NACK),
        // …and the sensor's NACK: each time the next transaction selects
        // and reads back anew.
        select(5),
        read_back(0x20),
        start().with_error(NACK),
        select(5),
        read_back(0x20),
        start(),
    ];
    let (mux, _) = mux(&expected, &[]);
    {
        let mut s = sensor(&mux, 5);
        let errors: Vec<_> = (0..4).map(|_| s.start_conversion().unwrap_err()).collect();
        let errors: Vec<_> = errors
            .into_iter()
            .map(|e| match e {
                mprls::Error::I2c(e) => e,
                other => panic!("{other:?}"),
            })
            .collect();
        assert_eq!(
            errors,
            [
                Error::Mismatch {
                    wanted: 0x20,
                    read: 0x40
                },
                Error::Mux(NACK_MSR),
                Error::Mux(NACK_MSR),
                Error::Device(NACK_MSR),
            ]
        );
        s.start_conversion().unwrap();
    }
    done(mux);
}

#[test]
fn a_sensor_nack_is_missing_a_mux_nack_is_not() {
    let expected = [
        select(1),
        read_back(0x02),
        Transaction::read(ADDR, vec![0; 4]).with_error(NACK),
        select(1).with_error(NACK),
    ];
    let (mux, _) = mux(&expected, &[]);
    {
        let mut s = sensor(&mux, 1);
        let Err(mprls::Error::I2c(sensor_nack)) = s.read() else {
            panic!()
        };
        let Err(mprls::Error::I2c(mux_nack)) = s.read() else {
            panic!()
        };
        // The controller's NACK comes with BUS_BUSY set; it is still a NACK.
        assert_eq!(sensor_nack, Error::Device(NACK_MSR));
        assert_eq!(
            sensor_nack.kind(),
            ErrorKind::NoAcknowledge(NoAcknowledgeSource::Unknown)
        );
        assert_eq!(sensor_nack.diagnosis(), Diagnosis::Missing);
        // A mux that does not answer is no missing sensor, by kind either.
        assert_eq!(mux_nack, Error::Mux(NACK_MSR));
        assert_eq!(mux_nack.kind(), ErrorKind::Other);
        assert_eq!(mux_nack.diagnosis(), Diagnosis::Bus);
    }
    done(mux);
}

#[test]
fn other_bus_errors_are_bus_diagnoses() {
    let expected = [
        select(0).with_error(LOST),
        select(0),
        read_back(0x01),
        start().with_error(LOST),
    ];
    let (mux, _) = mux(&expected, &[]);
    {
        let mut s = sensor(&mux, 0);
        for expected in [Error::Mux(LOST_MSR), Error::Device(LOST_MSR)] {
            let Err(mprls::Error::I2c(e)) = s.start_conversion() else {
                panic!()
            };
            assert_eq!(e, expected);
            assert_eq!(e.kind(), ErrorKind::ArbitrationLoss);
            assert_eq!(e.diagnosis(), Diagnosis::Bus);
        }
    }
    done(mux);
}

/// Runs `calls` start conversions and returns, for each, whether it called
/// `recover()` and whether it succeeded.
fn starts(s: &mut Sensor, recovered: &Cell<u32>, calls: usize) -> Vec<(bool, bool)> {
    (0..calls)
        .map(|_| {
            let before = recovered.get();
            let result = s.start_conversion();
            if let Err(e) = &result {
                assert_eq!(e, &mprls::Error::I2c(Error::BusStuck));
            }
            (recovered.get() > before, result.is_ok())
        })
        .collect()
}

/// The calls that tried to recover.
fn recovering(calls: &[(bool, bool)]) -> Vec<usize> {
    calls
        .iter()
        .enumerate()
        .filter_map(|(i, &(recovered, _))| recovered.then_some(i))
        .collect()
}

#[test]
fn a_stuck_bus_is_refused_without_the_bus_and_recovered_with_back_off() {
    let expected = [
        // The select times out with SDA low.
        select(1).with_error(STUCK),
        // The fourth recovery frees it; nothing touches the bus before.
        select(1),
        read_back(0x02),
        start(),
    ];
    let (mux, recovered) = mux(&expected, &[false, false, false, true]);
    {
        let mut s = sensor(&mux, 1);
        let Err(mprls::Error::I2c(e)) = s.start_conversion() else {
            panic!()
        };
        assert_eq!(e, Error::BusStuck);
        assert_eq!(e.diagnosis(), Diagnosis::BusStuck);
        assert_eq!(e.kind(), ErrorKind::Bus);
        assert_eq!(
            recovered.get(),
            0,
            "recovery waits for the next transaction"
        );
        let calls = starts(&mut s, &recovered, 15);
        // Recovery at once, then after 1, 3, 7 refused transactions.
        assert_eq!(recovering(&calls), [0, 2, 6, 14]);
        let ok: Vec<bool> = calls.iter().map(|&(_, ok)| ok).collect();
        assert_eq!(ok.iter().filter(|&&ok| ok).count(), 1);
        assert_eq!(
            ok.last(),
            Some(&true),
            "the freed bus carries the transaction"
        );
    }
    done(mux);
}

#[test]
fn the_back_off_is_capped() {
    let max = usize::from(RECOVERY_WAIT_MAX);
    assert_eq!(max, 31);
    let gaps = [1, 3, 7, 15, max, max, max, max, max];
    let mut recoveries = vec![false; gaps.len()];
    recoveries.push(true);
    let expected = [
        select(0).with_error(STUCK),
        select(0),
        read_back(0x01),
        start(),
    ];
    let (mux, recovered) = mux(&expected, &recoveries);
    {
        let mut s = sensor(&mux, 0);
        assert!(s.start_conversion().is_err());
        let calls_n = 1 + gaps.iter().map(|g| g + 1).sum::<usize>();
        let calls = starts(&mut s, &recovered, calls_n);
        let at = recovering(&calls);
        let refused: Vec<usize> = at.windows(2).map(|w| w[1] - w[0] - 1).collect();
        assert_eq!(refused, gaps);
        assert_eq!(calls.last(), Some(&(true, true)));
    }
    done(mux);
}

#[test]
fn a_sensor_transaction_timing_out_makes_the_bus_stuck_too() {
    let expected = [
        select(4),
        read_back(0x10),
        data([0; 4]).with_error(STUCK),
        select(4),
        read_back(0x10),
        data([0x40, 0x80, 0x00, 0x00]),
    ];
    let (mux, recovered) = mux(&expected, &[true]);
    {
        let mut s = sensor(&mux, 4);
        assert_eq!(s.read(), Err(mprls::Error::I2c(Error::BusStuck)));
        assert_eq!(s.read().unwrap().counts, 0x80_0000);
        assert_eq!(recovered.get(), 1);
    }
    done(mux);
}

#[test]
fn a_bus_that_sticks_again_after_recovery_backs_off_further_until_it_works() {
    let expected = [
        select(2).with_error(STUCK),
        // Each recovery says the bus is free, and it sticks again at once,
        // on the select or on the read-back…
        select(2).with_error(STUCK),
        select(2),
        read_back(0).with_error(STUCK),
        // …until the third carries a transaction.
        select(2),
        read_back(0x04),
        start(),
        // A new episode starts from the shortest wait again.
        select(2).with_error(STUCK),
        select(2),
        read_back(0x04),
        start(),
    ];
    let (mux, recovered) = mux(&expected, &[true, true, true, true]);
    {
        let mut s = sensor(&mux, 2);
        assert!(s.start_conversion().is_err());
        let calls = starts(&mut s, &recovered, 7);
        assert_eq!(recovering(&calls), [0, 2, 6]);
        assert_eq!(calls.last(), Some(&(true, true)));
        assert!(s.start_conversion().is_err());
        assert_eq!(starts(&mut s, &recovered, 1), [(true, true)]);
    }
    done(mux);
}

#[test]
fn write_read_and_transaction_pass_through_as_they_are() {
    let expected = [
        confirmed(6).as_slice(),
        &[Transaction::write_read(ADDR, vec![0x12], vec![0x34, 0x56])],
        &confirmed(6),
        &[
            Transaction::transaction_start(ADDR),
            Transaction::write(ADDR, vec![0xAA, 0, 0]),
            Transaction::read(ADDR, vec![0x40]),
            Transaction::transaction_end(ADDR),
        ],
    ]
    .concat();
    let (mux, _) = mux(&expected, &[]);
    {
        let mut bus = mux.channel(6).unwrap();
        let mut buf = [0; 2];
        bus.write_read(ADDR, &[0x12], &mut buf).unwrap();
        assert_eq!(buf, [0x34, 0x56]);
        let mut status = [0];
        bus.transaction(
            ADDR,
            &mut [
                Operation::Write(&[0xAA, 0, 0]),
                Operation::Read(&mut status),
            ],
        )
        .unwrap();
        assert_eq!(status, [0x40]);
    }
    done(mux);
}

#[test]
fn channels_are_0_to_7_at_the_muxs_address() {
    let expected = [
        Transaction::write(0x77, vec![0x80]),
        Transaction::read(0x77, vec![0x80]),
        start(),
    ];
    let recovered = Rc::new(Cell::new(0));
    let bus = Lpi2c {
        mock: Mock::new(&expected),
        recoveries: VecDeque::new(),
        recovered,
    };
    let mux = Tca9548a::new(bus, 0x77);
    assert_eq!(mux.address(), 0x77);
    assert!(mux.channel(8).is_none());
    assert!(mux.channel(u8::MAX).is_none());
    Mprls::new(mux.channel(7).unwrap(), ADDR)
        .start_conversion()
        .unwrap();
    done(mux);
}

#[test]
fn find_sensors_reports_which_channels_answer() {
    let expected = [
        confirmed(0).as_slice(),
        &[status()],
        &confirmed(1),
        &[Transaction::read(ADDR, vec![0]).with_error(NACK)],
        &confirmed(2),
        &[status()],
        &confirmed(3),
        &[status()],
        &confirmed(4),
        &[Transaction::read(ADDR, vec![0]).with_error(NACK)],
        &confirmed(5),
        // Present but unpowered still counts as present.
        &[Transaction::read(ADDR, vec![0x00])],
    ]
    .concat();
    let (mux, _) = mux(&expected, &[]);
    assert_eq!(find_sensors(&mux, &[0, 1, 2, 3, 4, 5], ADDR), Ok(0b10_1101));
    done(mux);
}

#[test]
fn find_sensors_tells_a_missing_mux_from_an_empty_channel() {
    let (mux, _) = mux(&[select(0).with_error(NACK)], &[]);
    assert_eq!(
        find_sensors(&mux, &[0, 1], ADDR),
        Err(ScanError::Channel {
            channel: 0,
            error: Error::Mux(NACK_MSR)
        })
    );
    done(mux);
}

#[test]
fn find_sensors_stops_at_a_mux_elsewhere() {
    let expected = [
        confirmed(0).as_slice(),
        &[status()],
        &[select(1), read_back(0x04)],
    ]
    .concat();
    let (mux, _) = mux(&expected, &[]);
    assert_eq!(
        find_sensors(&mux, &[0, 1, 2], ADDR),
        Err(ScanError::Channel {
            channel: 1,
            error: Error::Mismatch {
                wanted: 0x02,
                read: 0x04
            }
        })
    );
    done(mux);
}

#[test]
fn find_sensors_reports_other_probe_errors_with_the_channel() {
    let expected = [
        confirmed(1).as_slice(),
        &[Transaction::read(ADDR, vec![0]).with_error(LOST)],
    ]
    .concat();
    let (mux, _) = mux(&expected, &[]);
    let err = find_sensors(&mux, &[1, 2], ADDR).unwrap_err();
    assert_eq!(
        err,
        ScanError::Channel {
            channel: 1,
            error: Error::Device(LOST_MSR)
        }
    );
    assert!(err.to_string().starts_with("channel 1: bus error"), "{err}");
    done(mux);
}

#[test]
fn find_sensors_on_a_stuck_bus_says_so() {
    let (mux, _) = mux(&[select(0).with_error(STUCK)], &[]);
    let err = find_sensors(&mux, &[0], ADDR).unwrap_err();
    assert_eq!(
        err,
        ScanError::Channel {
            channel: 0,
            error: Error::BusStuck
        }
    );
    assert_eq!(err.to_string(), "channel 0: bus stuck");
    done(mux);
}

#[test]
fn find_sensors_rejects_channel_8_before_touching_the_bus() {
    let (mux, _) = mux(&[], &[]);
    assert_eq!(
        find_sensors(&mux, &[8], ADDR),
        Err(ScanError::InvalidChannel(8))
    );
    done(mux);
}
