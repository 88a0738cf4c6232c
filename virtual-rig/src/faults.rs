//! Every fault the virtual rig can make (docs/faults.md), as data: what
//! `otosense sim --fault` calls it, the status name the device must report,
//! how fast, and how to make the simulated part do it. The `sim` command,
//! the fault-table test and the soak all read this one table.

use crate::Rig;

/// One kind of fault.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Fault {
    /// Sensor unplugged: its address is not acknowledged.
    SensorMissing,
    /// Sensor reports a memory error.
    SensorError,
    /// Sensor stays busy.
    SensorBusy,
    /// Sensor answers OK, always with the same count.
    SensorStuck,
    /// The mux switches to the next channel, not the one asked for.
    MuxWrong,
    /// A device holds SDA low: every transaction fails.
    BusStuck,
    /// The pump controller stops answering.
    PumpSilent,
    /// The pump controller refuses every request.
    PumpRefuse,
    /// The pump controller restarts: positions read 0, its settings lost.
    PumpReset,
    /// The actuator loses fluid at 100 µL/s, its pump standing still.
    ActuatorLeak,
    /// The device restarts, as a watchdog reset would.
    DeviceReset,
}

impl Fault {
    /// Every kind, in the order of docs/faults.md.
    pub const ALL: [Fault; 11] = [
        Self::SensorMissing,
        Self::SensorError,
        Self::SensorBusy,
        Self::SensorStuck,
        Self::MuxWrong,
        Self::BusStuck,
        Self::PumpSilent,
        Self::PumpRefuse,
        Self::PumpReset,
        Self::ActuatorLeak,
        Self::DeviceReset,
    ];

    /// Its name in `sim --fault`; `N` stands for a sensor's or actuator's
    /// number (1-based) where [`Fault::numbered`].
    pub const fn name(self) -> &'static str {
        match self {
            Self::SensorMissing => "sensorN-missing",
            Self::SensorError => "sensorN-error",
            Self::SensorBusy => "sensorN-busy",
            Self::SensorStuck => "sensorN-stuck",
            Self::MuxWrong => "mux-wrong",
            Self::BusStuck => "bus-stuck",
            Self::PumpSilent => "pump-silent",
            Self::PumpRefuse => "pump-refuse",
            Self::PumpReset => "pump-reset",
            Self::ActuatorLeak => "actuatorN-leak",
            Self::DeviceReset => "device-reset",
        }
    }

    /// Whether it belongs to one sensor or actuator.
    pub const fn numbered(self) -> bool {
        matches!(
            self,
            Self::SensorMissing
                | Self::SensorError
                | Self::SensorBusy
                | Self::SensorStuck
                | Self::ActuatorLeak
        )
    }

    /// The status name the device reports for it (`None`: a restart, seen
    /// as the alarm from the first frame).
    pub const fn status(self) -> Option<&'static str> {
        Some(match self {
            Self::SensorMissing => "sensor_missing",
            Self::SensorError => "sensor_error",
            Self::SensorBusy => "sensor_timeout",
            Self::SensorStuck => "sensor_stuck",
            Self::MuxWrong => "mux_mismatch",
            Self::BusStuck => "bus_stuck",
            Self::PumpSilent => "pump_stale",
            Self::PumpRefuse => "pump_error",
            Self::PumpReset => "pump_reset",
            Self::ActuatorLeak => "pressure_implausible",
            Self::DeviceReset => return None,
        })
    }

    /// How soon after it starts the device must report it (µs).
    pub const fn latency_us(self) -> u64 {
        match self {
            Self::SensorMissing
            | Self::SensorError
            | Self::MuxWrong
            | Self::BusStuck
            | Self::DeviceReset => 12_000,
            Self::SensorBusy => 30_000,
            Self::PumpSilent | Self::PumpRefuse => 60_000,
            Self::SensorStuck | Self::PumpReset => 100_000,
            Self::ActuatorLeak => 3_000_000,
        }
    }

    /// Whether it clears by itself once its cause goes (a pump reset is
    /// latched until the pumps are re-referenced; a restart has no end).
    pub const fn ends_by_itself(self) -> bool {
        !matches!(self, Self::PumpReset | Self::DeviceReset)
    }

    /// The kind `sim --fault` names `what`, and its 0-based index (0 for
    /// kinds that are not numbered); `None` for no kind.
    pub fn parse(what: &str) -> Option<(Self, usize)> {
        Self::ALL.into_iter().find_map(|f| {
            let name = f.name();
            let Some((before, after)) = name.split_once('N') else {
                return (what == name).then_some((f, 0));
            };
            let n = what.strip_prefix(before)?.strip_suffix(after)?;
            let n: usize = n.parse().ok().filter(|n| (1..=8).contains(n))?;
            Some((f, n - 1))
        })
    }

    /// Starts (`on`) or ends it on `rig`, for sensor or actuator `index`
    /// (0-based) where numbered. Ending a restart does nothing.
    pub fn apply<const N: usize>(self, rig: &mut Rig<N>, index: usize, on: bool) {
        let injector = rig.injector();
        match self {
            Self::SensorMissing => {
                injector.sensor(index, |f| f.absent = on);
            }
            Self::SensorError => {
                injector.sensor(index, |f| f.error_bits = if on { 0x04 } else { 0 });
            }
            Self::SensorBusy => {
                injector.sensor(index, |f| f.stuck_busy = on);
            }
            Self::SensorStuck => {
                injector.sensor(index, |f| f.stuck = on);
            }
            Self::MuxWrong => injector.bus(|f| f.mux_wrong = on),
            Self::BusStuck => injector.bus(|f| f.stuck = on),
            Self::PumpSilent => injector.pumps(|f| f.silent = on),
            Self::PumpRefuse => injector.pumps(|f| f.refuse = on),
            Self::PumpReset => injector.pumps(|f| f.reset = on),
            Self::ActuatorLeak => rig.leak(index, on),
            Self::DeviceReset => {
                if on {
                    rig.reset_device();
                }
            }
        }
    }
}
