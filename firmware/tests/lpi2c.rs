//! The LPI2C status bits as errors: every flag alone, and the combinations
//! the controller really reports.

use embedded_hal::i2c::{Error as _, ErrorKind, NoAcknowledgeSource};
use firmware::lpi2c::{Lpi2cError, Lpi2cFault};

const NDF: u32 = Lpi2cError::NACK_DETECTED;
const ALF: u32 = Lpi2cError::ARBITRATION_LOST;
const FEF: u32 = Lpi2cError::FIFO_ERROR;
const PLTF: u32 = Lpi2cError::PIN_LOW_TIMEOUT;
const MBF: u32 = Lpi2cError::CONTROLLER_BUSY;
const BBF: u32 = Lpi2cError::BUS_BUSY;

const NACK: ErrorKind = ErrorKind::NoAcknowledge(NoAcknowledgeSource::Unknown);

#[test]
fn the_bits_are_the_reference_manuals() {
    // i.MX RT1060 RM, LPI2C MSR; the same as imxrt-hal's ControllerStatus.
    assert_eq!(NDF, 0x0000_0400);
    assert_eq!(ALF, 0x0000_0800);
    assert_eq!(FEF, 0x0000_1000);
    assert_eq!(PLTF, 0x0000_2000);
    assert_eq!(MBF, 0x0100_0000);
    assert_eq!(BBF, 0x0200_0000);
}

#[test]
fn each_flag_alone() {
    let cases = [
        (NDF, Lpi2cFault::Nack, NACK),
        (ALF, Lpi2cFault::ArbitrationLost, ErrorKind::ArbitrationLoss),
        (PLTF, Lpi2cFault::PinLowTimeout, ErrorKind::Bus),
        (FEF, Lpi2cFault::FifoError, ErrorKind::Other),
        (BBF, Lpi2cFault::BusBusy, ErrorKind::Bus),
        (0, Lpi2cFault::Other, ErrorKind::Other),
        // Busy controller, transmit/receive data, end of packet, STOP
        // detected: none of them is an error by itself.
        (
            MBF | 0b11 | 1 << 8 | 1 << 9,
            Lpi2cFault::Other,
            ErrorKind::Other,
        ),
    ];
    for (bits, fault, kind) in cases {
        let e = Lpi2cError(bits);
        assert_eq!(e.fault(), fault, "{bits:#010x}");
        assert_eq!(e.kind(), kind, "{bits:#010x}");
    }
}

#[test]
fn a_nack_with_the_bus_still_busy_is_a_nack() {
    // What the controller reports for a missing sensor: imxrt-hal 0.6.0's
    // kind() calls this ErrorKind::Bus.
    for bits in [NDF | BBF, NDF | BBF | MBF, NDF | MBF] {
        let e = Lpi2cError(bits);
        assert_eq!(e.fault(), Lpi2cFault::Nack, "{bits:#010x}");
        assert_eq!(e.kind(), NACK, "{bits:#010x}");
        assert!(!e.is_pin_low_timeout());
    }
}

#[test]
fn the_order_nack_arbitration_pin_low_fifo_busy() {
    let cases = [
        (NDF | ALF | PLTF | FEF | BBF, Lpi2cFault::Nack),
        (ALF | PLTF | FEF | BBF, Lpi2cFault::ArbitrationLost),
        (PLTF | FEF | BBF, Lpi2cFault::PinLowTimeout),
        (FEF | BBF, Lpi2cFault::FifoError),
        (BBF | MBF, Lpi2cFault::BusBusy),
    ];
    for (bits, fault) in cases {
        assert_eq!(Lpi2cError(bits).fault(), fault, "{bits:#010x}");
    }
}

#[test]
fn a_stuck_line_is_a_bus_error_told_apart_by_its_bit() {
    // SDA held low: the transfer times out with the bus busy.
    let stuck = Lpi2cError(PLTF | BBF);
    assert_eq!(stuck.kind(), ErrorKind::Bus);
    assert!(stuck.is_pin_low_timeout());
    // A bus merely busy is the same kind, but not stuck.
    let busy = Lpi2cError(BBF);
    assert_eq!(busy.kind(), ErrorKind::Bus);
    assert!(!busy.is_pin_low_timeout());
    // The timeout counts even behind a (stale) NACK flag.
    assert!(Lpi2cError(NDF | PLTF | BBF).is_pin_low_timeout());
    assert_eq!(Lpi2cError(NDF | PLTF | BBF).kind(), NACK);
}
