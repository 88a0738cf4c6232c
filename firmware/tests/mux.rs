//! MPRLS sensors behind a TCA9548A through xca9548a 1.0: the exact bytes the
//! mux adds, and the start-up scan.

use embedded_hal::i2c::{Error as _, ErrorKind, NoAcknowledgeSource};
use embedded_hal_mock::eh1::i2c::{Mock, Transaction};
use firmware::mprls::{self, DEFAULT_ADDRESS, Error, Mprls, ScanError, find_sensors};
use xca9548a::{SlaveAddr, Xca9548a};

const MUX: u8 = 0x70;
const ADDR: u8 = 0x18;
const NACK: ErrorKind = ErrorKind::NoAcknowledge(NoAcknowledgeSource::Address);

fn select(channel: u8) -> Transaction {
    Transaction::write(MUX, vec![1 << channel])
}

fn start() -> Transaction {
    Transaction::write(ADDR, vec![0xAA, 0x00, 0x00])
}

fn data(bytes: [u8; 4]) -> Transaction {
    Transaction::read(ADDR, bytes.to_vec())
}

#[test]
fn mprls_over_a_split_channel_selects_once_then_uses_the_cache() {
    let expected = [
        // First use of channel 2: one extra 1-byte write to the mux.
        select(2),
        start(),
        // Same channel again: xca9548a caches the mask, no select.
        data([0x40, 0x80, 0x00, 0x00]),
    ];
    let mux = Xca9548a::new(Mock::new(&expected), SlaveAddr::default());
    {
        let parts = mux.split();
        let mut sensor = Mprls::new(parts.i2c2, DEFAULT_ADDRESS);
        sensor.start_conversion().unwrap();
        let sample = sensor.read().unwrap();
        assert_eq!(sample.counts, 0x80_0000);
    }
    mux.destroy().done();
}

#[test]
fn each_channel_change_costs_one_select_write() {
    let expected = [
        select(0),
        start(),
        select(1),
        start(),
        select(0),
        data([0x40, 0x19, 0x99, 0x9A]),
        select(1),
        data([0x40, 0xE6, 0x66, 0x66]),
    ];
    let mut bus = Mock::new(&expected);
    {
        let mux = Xca9548a::new(bus.clone(), SlaveAddr::default());
        let parts = mux.split();
        let mut sensors = [
            Mprls::new(parts.i2c0, DEFAULT_ADDRESS),
            Mprls::new(parts.i2c1, DEFAULT_ADDRESS),
        ];
        for s in &mut sensors {
            s.start_conversion().unwrap();
        }
        let counts: Vec<u32> = sensors
            .iter_mut()
            .map(|s| s.read().unwrap().counts)
            .collect();
        assert_eq!(counts, [mprls::COUNTS_MIN, mprls::COUNTS_MAX]);
    }
    bus.done();
}

#[test]
fn read_then_restart_on_the_same_channel_needs_one_select_per_sensor() {
    // The cycle order the budget assumes: for each sensor, read the last
    // conversion and start the next while its channel is selected.
    let expected = [
        select(0),
        data([0x40, 0x80, 0x00, 0x00]),
        start(),
        select(1),
        data([0x40, 0x80, 0x00, 0x00]),
        start(),
    ];
    let mut bus = Mock::new(&expected);
    {
        let mux = Xca9548a::new(bus.clone(), SlaveAddr::default());
        let parts = mux.split();
        let mut sensors = [
            Mprls::new(parts.i2c0, DEFAULT_ADDRESS),
            Mprls::new(parts.i2c1, DEFAULT_ADDRESS),
        ];
        for s in &mut sensors {
            s.read().unwrap();
            s.start_conversion().unwrap();
        }
    }
    bus.done();
}

#[test]
fn sensor_nack_through_the_mux_is_an_i2c_error_with_nack_kind() {
    let expected = [select(3), start().with_error(NACK)];
    let mut bus = Mock::new(&expected);
    {
        let mux = Xca9548a::new(bus.clone(), SlaveAddr::default());
        let parts = mux.split();
        let mut sensor = Mprls::new(parts.i2c3, DEFAULT_ADDRESS);
        let err = sensor.start_conversion().unwrap_err();
        let Error::I2c(inner) = err else {
            panic!("expected a bus error, got {err:?}");
        };
        assert!(matches!(inner, xca9548a::Error::I2C(NACK)));
        assert_eq!(inner.kind(), NACK);
    }
    bus.done();
}

#[test]
fn mux_nack_looks_the_same_as_a_sensor_nack_and_is_retried() {
    // xca9548a maps a NACK of the mux's own address to the same
    // `Error::I2C(NoAcknowledge)` as the sensor's: the caller cannot tell
    // them apart through a split proxy. The failed select is not cached,
    // so the next transaction selects again.
    let expected = [
        select(4).with_error(NACK),
        select(4),
        start().with_error(NACK),
    ];
    let mut bus = Mock::new(&expected);
    {
        let mux = Xca9548a::new(bus.clone(), SlaveAddr::default());
        let parts = mux.split();
        let mut sensor = Mprls::new(parts.i2c4, DEFAULT_ADDRESS);
        let mux_nack = sensor.start_conversion().unwrap_err();
        let sensor_nack = sensor.start_conversion().unwrap_err();
        assert_eq!(format!("{mux_nack:?}"), format!("{sensor_nack:?}"));
        assert!(matches!(mux_nack, Error::I2c(xca9548a::Error::I2C(NACK))));
    }
    bus.done();
}

#[test]
fn find_sensors_reports_which_channels_answer() {
    let expected = [
        select(0),
        Transaction::read(ADDR, vec![0x40]),
        select(1),
        Transaction::read(ADDR, vec![0]).with_error(NACK),
        select(2),
        Transaction::read(ADDR, vec![0x40]),
        select(3),
        Transaction::read(ADDR, vec![0x40]),
        select(4),
        Transaction::read(ADDR, vec![0]).with_error(NACK),
        select(5),
        // Present but unpowered still counts as present.
        Transaction::read(ADDR, vec![0x00]),
        // The mask is cached as channel 5, so a proxy on 5 does not select.
        start(),
    ];
    let mut bus = Mock::new(&expected);
    {
        let mut mux = Xca9548a::new(bus.clone(), SlaveAddr::default());
        let present = find_sensors(&mut mux, &[0, 1, 2, 3, 4, 5], ADDR).unwrap();
        assert_eq!(present, 0b10_1101);
        let parts = mux.split();
        Mprls::new(parts.i2c5, ADDR).start_conversion().unwrap();
    }
    bus.done();
}

#[test]
fn find_sensors_tells_a_missing_mux_from_an_empty_channel() {
    let mut bus = Mock::new(&[select(0).with_error(NACK)]);
    {
        let mut mux = Xca9548a::new(bus.clone(), SlaveAddr::default());
        let err = find_sensors(&mut mux, &[0, 1], ADDR).unwrap_err();
        assert_eq!(
            err,
            ScanError::Select {
                channel: 0,
                error: NACK
            }
        );
    }
    bus.done();
}

#[test]
fn find_sensors_reports_other_probe_errors_with_the_channel() {
    let expected = [
        select(1),
        Transaction::read(ADDR, vec![0]).with_error(ErrorKind::ArbitrationLoss),
    ];
    let mut bus = Mock::new(&expected);
    {
        let mut mux = Xca9548a::new(bus.clone(), SlaveAddr::default());
        let err = find_sensors(&mut mux, &[1, 2], ADDR).unwrap_err();
        assert_eq!(
            err,
            ScanError::Probe {
                channel: 1,
                error: ErrorKind::ArbitrationLoss
            }
        );
    }
    bus.done();
}

#[test]
fn find_sensors_rejects_channel_8_before_touching_the_bus() {
    let mut bus = Mock::new(&[]);
    {
        let mut mux = Xca9548a::new(bus.clone(), SlaveAddr::default());
        assert_eq!(
            find_sensors(&mut mux, &[8], ADDR),
            Err(ScanError::InvalidChannel(8))
        );
    }
    bus.done();
}

#[test]
fn find_sensors_at_another_mux_address() {
    let expected = [
        Transaction::write(0x77, vec![0x80]),
        Transaction::read(ADDR, vec![0x40]),
    ];
    let mut bus = Mock::new(&expected);
    {
        let mut mux = Xca9548a::new(bus.clone(), SlaveAddr::Alternative(true, true, true));
        assert_eq!(find_sensors(&mut mux, &[7], ADDR), Ok(0x80));
    }
    bus.done();
}
