//! The pressure sensors' answers: the MPRLS driver's status and count
//! decoding and its conversion polling, on a bus whose every byte read
//! (and every failure) comes from the input: a measurement is only ever
//! a powered, idle, unsaturated status with its 24-bit count.
#![no_main]

use std::cell::Cell;

use embedded_hal::i2c::{ErrorKind, I2c, NoAcknowledgeSource, Operation};
use firmware::{
    Clock,
    mprls::{COUNTS_MAX, Conversion, Mprls, Status, Timing, counts_to_kpa},
};
use libfuzzer_sys::fuzz_target;

/// A bus that answers from the input: per transaction one byte says
/// whether it fails, then each read takes its bytes.
struct Bus<'a> {
    data: &'a [u8],
}

impl Bus<'_> {
    fn next(&mut self) -> u8 {
        let (&b, rest) = self.data.split_first().unwrap_or((&0, &[]));
        self.data = rest;
        b
    }
}

impl embedded_hal::i2c::ErrorType for Bus<'_> {
    type Error = ErrorKind;
}

impl I2c for Bus<'_> {
    fn transaction(&mut self, _address: u8, ops: &mut [Operation<'_>]) -> Result<(), ErrorKind> {
        match self.next() % 8 {
            0 => return Err(ErrorKind::NoAcknowledge(NoAcknowledgeSource::Address)),
            1 => return Err(ErrorKind::Bus),
            _ => {}
        }
        for op in ops {
            if let Operation::Read(buf) = op {
                for b in buf.iter_mut() {
                    *b = self.next();
                }
            }
        }
        Ok(())
    }
}

struct Time(Cell<u64>);

impl Clock for Time {
    fn now_us(&self) -> u64 {
        self.0.get()
    }
}

fuzz_target!(|data: &[u8]| {
    // The first quarter says what the driver does, the rest is the bus's.
    let (ops, answers) = data.split_at(data.len() / 4);
    let mut sensor = Mprls::new(Bus { data: answers }, 0x18);
    let time = Time(Cell::new(0));
    let mut conversion = None;
    for &op in ops {
        time.0.set(time.0.get() + u64::from(op) * 997);
        match op % 5 {
            0 => {
                if let Ok(sample) = sensor.read() {
                    assert!(sample.counts < 1 << 24);
                    assert_eq!(
                        sample.pressure_kpa.to_bits(),
                        counts_to_kpa(sample.counts).to_bits()
                    );
                }
            }
            1 => {
                if let Ok(status) = sensor.read_status()
                    && status.check::<()>().is_ok()
                {
                    assert_eq!(status.0 & Status::MASK, Status::POWERED);
                }
            }
            2 => {
                let _ = sensor.probe();
            }
            3 => conversion = Conversion::start(&mut sensor, &time, Timing::DEFAULT).ok(),
            _ => {
                if let Some(c) = &conversion
                    && let std::task::Poll::Ready(Ok(sample)) = c.poll(&mut sensor, &time, None)
                {
                    assert!(sample.counts < 1 << 24);
                }
            }
        }
    }
    let kpa = counts_to_kpa(COUNTS_MAX);
    assert!(kpa.is_finite());
});
