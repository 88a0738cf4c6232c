//! The rig's I²C bus: a TCA9548A at 0x70 with one MPRLS0025PA at 0x18 on
//! each of its first channels. Sensors take 5 ms to convert, report busy
//! meanwhile, and can be pulled out, stuck busy or made to report errors.

use std::{cell::RefCell, rc::Rc};

use embedded_hal::i2c::{ErrorKind, NoAcknowledgeSource, Operation};
use firmware::{Clock, mprls};

use crate::{SimTime, plant::Plant};

/// The mux's address (A0..A2 low).
pub const MUX_ADDRESS: u8 = 0x70;
/// Conversion time of a simulated sensor (µs).
pub const CONVERSION_US: u64 = 5_000;
/// One I²C clock at 400 kHz (ns).
const CLOCK_NS: u64 = 2_500;

/// Time a transaction holds the bus: an address byte per operation, the
/// data bytes, and start/stop.
fn bus_time_us(ops: &[Operation<'_>]) -> u64 {
    let bytes: usize = ops
        .iter()
        .map(|op| {
            1 + match op {
                Operation::Write(b) => b.len(),
                Operation::Read(b) => b.len(),
            }
        })
        .sum();
    ((bytes as u64 * 9 + 2) * CLOCK_NS).div_ceil(1_000)
}

/// What can be done to one sensor.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct SensorFaults {
    /// Unplugged: its address is not acknowledged.
    pub absent: bool,
    /// Never finishes converting.
    pub stuck_busy: bool,
    /// Status bits it reports (0x04 memory error, 0x01 saturation; clearing
    /// 0x40 "powered" is done with `unpowered`).
    pub error_bits: u8,
    /// Reports "not powered".
    pub unpowered: bool,
}

struct SimSensor {
    converting_until: Option<u64>,
    counts: u32,
}

/// The bus, shared by the mux driver. Each transaction takes its time on
/// a 400 kHz wire (9 clocks a byte, 2 for start and stop), so the device
/// loop's rate includes the bus's cost.
pub struct SimBus {
    time: SimTime,
    plant: Rc<RefCell<Plant>>,
    sensors: Vec<SimSensor>,
    faults: Rc<RefCell<Vec<SensorFaults>>>,
    mask: u8,
    /// Transactions seen, per address (for tests of the bus budget).
    pub transactions: u64,
}

/// A simulated bus error.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct BusError(pub ErrorKind);

impl embedded_hal::i2c::Error for BusError {
    fn kind(&self) -> ErrorKind {
        self.0
    }
}

const NACK: BusError = BusError(ErrorKind::NoAcknowledge(NoAcknowledgeSource::Address));

/// Inverse of transfer function A: the sensor's count for a pressure.
fn kpa_to_counts(kpa: f64) -> u32 {
    let (lo, hi) = (f64::from(mprls::COUNTS_MIN), f64::from(mprls::COUNTS_MAX));
    let span = f64::from(mprls::PRESSURE_MAX_KPA - mprls::PRESSURE_MIN_KPA);
    let counts = lo + (kpa - f64::from(mprls::PRESSURE_MIN_KPA)) * (hi - lo) / span;
    counts.round().clamp(0.0, f64::from(0x00FF_FFFFu32)) as u32
}

impl SimBus {
    /// A bus with one sensor per entry of `faults`, on channels 0.., reading `plant`.
    pub fn new(
        time: SimTime,
        plant: Rc<RefCell<Plant>>,
        faults: Rc<RefCell<Vec<SensorFaults>>>,
    ) -> Self {
        let n = faults.borrow().len();
        let sensors = (0..n)
            .map(|_| SimSensor {
                converting_until: None,
                counts: 0,
            })
            .collect();
        Self {
            time,
            plant,
            sensors,
            faults,
            mask: 0,
            transactions: 0,
        }
    }

    fn sensor_transaction(&mut self, ops: &mut [Operation<'_>]) -> Result<(), BusError> {
        let channel = match self.mask.count_ones() {
            0 => return Err(NACK),
            1 => self.mask.trailing_zeros() as usize,
            // Several sensors answering one address at once: garbage on the bus.
            _ => return Err(BusError(ErrorKind::Bus)),
        };
        let now = self.time.now_us();
        let t_s = now as f64 * 1e-6;
        let (Some(sensor), Some(faults)) = (
            self.sensors.get_mut(channel),
            self.faults.borrow().get(channel).copied(),
        ) else {
            return Err(NACK);
        };
        if faults.absent {
            // Pulled out: whatever it was doing is lost.
            sensor.converting_until = None;
            return Err(NACK);
        }
        for op in ops {
            match op {
                Operation::Write(bytes) => {
                    if bytes == &mprls::START_CONVERSION {
                        sensor.converting_until = Some(if faults.stuck_busy {
                            u64::MAX
                        } else {
                            now + CONVERSION_US
                        });
                    }
                }
                Operation::Read(buf) => {
                    let busy = sensor.converting_until.is_some_and(|end| now < end);
                    if !busy && sensor.converting_until.take().is_some() {
                        let kpa = self.plant.borrow_mut().pressure_kpa(channel, t_s);
                        sensor.counts = kpa_to_counts(kpa);
                    }
                    let powered = if faults.unpowered {
                        0
                    } else {
                        mprls::Status::POWERED
                    };
                    let status =
                        powered | if busy { mprls::Status::BUSY } else { 0 } | faults.error_bits;
                    let [_, c2, c1, c0] = sensor.counts.to_be_bytes();
                    for (slot, byte) in buf.iter_mut().zip([status, c2, c1, c0]) {
                        *slot = byte;
                    }
                }
            }
        }
        Ok(())
    }
}

impl embedded_hal::i2c::ErrorType for SimBus {
    type Error = BusError;
}

impl embedded_hal::i2c::I2c for SimBus {
    fn transaction(&mut self, address: u8, ops: &mut [Operation<'_>]) -> Result<(), BusError> {
        self.transactions += 1;
        self.time.advance_us(bus_time_us(ops));
        match address {
            MUX_ADDRESS => {
                for op in ops {
                    match op {
                        Operation::Write(bytes) => {
                            if let Some(&mask) = bytes.last() {
                                self.mask = mask;
                            }
                        }
                        Operation::Read(buf) => buf.iter_mut().for_each(|b| *b = self.mask),
                    }
                }
                Ok(())
            }
            mprls::DEFAULT_ADDRESS => self.sensor_transaction(ops),
            _ => Err(NACK),
        }
    }
}
