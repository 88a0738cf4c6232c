//! The device loop: one cycle = sample → estimate → alarm → frame.
//!
//! [`Device::poll`] does whatever is due now and returns at once; the board
//! calls it in a tight loop. Each sensor converts on its own clock: when its
//! ~5 ms conversion is over it is read and restarted at once (one mux select
//! per sensor per cycle), pump positions are read round-robin in between,
//! and when every sensor has reported, the cycle's estimate is made, the
//! alarm driven and the frame queued for the host. Nothing waits: a missing
//! sensor, a stuck one, a silent pump or an absent host each cost at most a
//! bounded transaction and show up as a fault that raises the alarm.

use core::{fmt::Write as _, task::Poll};

use embedded_hal::{digital::OutputPin, i2c::I2c};
use embedded_io::{Read, ReadReady, Write, WriteReady};
use estimator_core::{
    AlarmLatch, Calibration, CalibrationError, Estimate, Estimator, Filter, History, MAX_ACTUATORS,
    Reading, Settings, Status, calibration::CALIBRATION_VERSION, zeroing::AmbientZeroing,
};
use protocol::{
    CalibrationSource, DeviceMessage, DeviceState, EstimateFrame, Hello, HostMessage, LogLevel,
    PROTOCOL_VERSION, RefuseReason, ResetCause, UploadAssembler,
    heapless::String,
    status::{Fault, status_word},
};

use crate::{
    alarm::AlarmOutput,
    clock::Clock,
    link::Link,
    mprls::{self, Conversion, Mprls},
    mux::{Diagnose, Diagnosis},
    tmcl::{PositionPoller, SyringeGeometry, Tmcl},
};

const _: () = assert!(protocol::MAX_ACTUATORS == MAX_ACTUATORS);

/// Largest postcard encoding of a `Calibration<f32>` (8 actuators, full
/// curves), with room to spare; a test pins it.
pub const CALIBRATION_BLOB_MAX: usize = 6144;
/// Bytes of frames waiting for the host: about 14 estimate frames (70 ms).
pub const TX_QUEUE: usize = 2048;

/// How the rig is put together and how the loop behaves.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct DeviceConfig<const N: usize> {
    /// Conversion time and timeout of the pressure sensors.
    pub sensor_timing: mprls::Timing,
    /// TMCL module address of the pump controller.
    pub module_address: u8,
    /// Motor number on the module of each actuator's pump.
    pub motors: [u8; N],
    /// Microsteps to µL, per pump.
    pub syringes: [SyringeGeometry; N],
    /// A pump position older than this is stale (µs).
    pub pump_max_age_us: u64,
    /// Each TMCL exchange must finish within this (µs).
    pub pump_timeout_us: u64,
    /// A cycle ends at the latest this long after the last (µs), reported or not.
    pub max_cycle_us: u64,
    /// Estimate and alarm settings at boot (compiled in); the host may replace them.
    pub settings: Settings<f32>,
    /// Take ambient pressure from the sensors while all volumes are zero at start.
    pub zero_on_start: bool,
    /// Why the device started (the board reads it from the chip).
    pub reset_cause: ResetCause,
    /// Faults of the board found at boot that hold until reset (a
    /// watchdog that would not start): every cycle carries them.
    pub latched_faults: Fault,
}

impl<const N: usize> DeviceConfig<N> {
    /// The paper's rig: motors 0..N on module 1, 50 ms pump staleness.
    pub fn new(syringes: [SyringeGeometry; N]) -> Self {
        let mut motors = [0u8; N];
        for (i, m) in motors.iter_mut().enumerate() {
            *m = u8::try_from(i).unwrap_or(u8::MAX);
        }
        Self {
            sensor_timing: mprls::Timing::DEFAULT,
            module_address: crate::tmcl::DEFAULT_MODULE_ADDRESS,
            motors,
            syringes,
            pump_max_age_us: 50_000,
            pump_timeout_us: 5_000,
            max_cycle_us: 12_000,
            settings: Settings::default(),
            zero_on_start: true,
            reset_cause: ResetCause::PowerOn,
            latched_faults: Fault::empty(),
        }
    }
}

/// One sensor and where its conversion stands.
struct Sensor<S> {
    device: Mprls<S>,
    conversion: Option<Conversion>,
    /// This cycle's result: a pressure, or the fault that stands for it.
    result: Option<Result<f32, Fault>>,
}

/// What one completed cycle produced.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Cycle {
    /// Frame sequence number.
    pub seq: u32,
    /// Device time at the end of the cycle (µs).
    pub t_us: u64,
    /// The volumes and pressures estimated from (NaN: unknown).
    pub reading: Reading<f32>,
    /// The estimator's result for them.
    pub estimate: Estimate<f32>,
    /// Device faults this cycle.
    pub faults: Fault,
    /// The alarm as driven (latched).
    pub alarm: bool,
    /// The frame was queued for the host (streaming, and room for it).
    pub sent: bool,
}

impl Cycle {
    /// The frame the host gets for this cycle, of `n` actuators.
    pub fn frame(&self, n: usize, frames_dropped: u32) -> EstimateFrame {
        EstimateFrame {
            seq: self.seq,
            t_us: self.t_us,
            frames_dropped,
            ..EstimateFrame::of_estimate(&self.reading, &self.estimate, n, self.faults, self.alarm)
        }
    }
}

/// The rig's device loop over `N` sensors and pumps.
pub struct Device<S, U, A, L, const N: usize> {
    sensors: [Sensor<S>; N],
    tmcl: Tmcl<U>,
    poller: PositionPoller<N>,
    pump_failed: [bool; N],
    /// The last check of the pump controller's reset marker failed.
    marker_failed: bool,
    output: AlarmOutput<A, L>,
    latch: AlarmLatch,
    link: Link<TX_QUEUE>,
    estimator: Option<Estimator<f32>>,
    calibration_source: CalibrationSource,
    zeroing: AmbientZeroing<f32>,
    /// The step's memory across readings (motion, plausibility, preloads).
    history: History<f32>,
    /// The rows' history: the estimates filtered, in order.
    filter: Filter<f32>,
    upload: UploadAssembler<CALIBRATION_BLOB_MAX>,
    /// Where a calibration is decoded before it is checked.
    staging: Calibration<f32>,
    config: DeviceConfig<N>,
    streaming: bool,
    seq: u32,
    /// Start of the running cycle; `None` before the first poll.
    cycle_start_us: Option<u64>,
    /// Time of the running poll, for messages sent from within it.
    now_us: u64,
    reported: Fault,
}

/// Why a calibration cannot be used on this rig.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum CalibrationRefusal {
    /// The bytes are not a postcard `Calibration<f32>`.
    Decode,
    /// It has another number of actuators than the rig.
    ActuatorCount {
        /// Actuators in the calibration.
        found: usize,
        /// Actuators on the rig.
        expected: usize,
    },
    /// It fails the estimator's checks.
    Invalid(estimator_core::CalibrationError),
}

impl core::fmt::Display for CalibrationRefusal {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        match self {
            Self::Decode => f.write_str("not a calibration"),
            Self::ActuatorCount { found, expected } => {
                write!(f, "{found} actuators, the rig has {expected}")
            }
            Self::Invalid(e) => write!(f, "{e}"),
        }
    }
}

/// Decodes a calibration blob into `staging` and, if it is valid for a rig
/// of `n` actuators, puts its estimator in `slot`; a refused one leaves
/// `slot` as it was. `staging` is the caller's (the device's), not the
/// stack's: a calibration is about 5.5 KB, and decoded by value it would
/// move through the stack several times.
pub fn load_calibration(
    blob: &[u8],
    n: usize,
    staging: &mut Calibration<f32>,
    slot: &mut Option<Estimator<f32>>,
) -> Result<(), CalibrationRefusal> {
    let mut deserializer = postcard::Deserializer::from_bytes(blob);
    Calibration::deserialize_into(&mut deserializer, staging)
        .map_err(|_| CalibrationRefusal::Decode)?;
    // Another version decodes to its version alone: refused for that, not
    // for its (unread) actuators.
    if staging.version != CALIBRATION_VERSION {
        return Err(CalibrationRefusal::Invalid(CalibrationError::Version(
            staging.version,
        )));
    }
    if staging.actuators.len() != n {
        return Err(CalibrationRefusal::ActuatorCount {
            found: staging.actuators.len(),
            expected: n,
        });
    }
    Estimator::load(slot, staging).map_err(CalibrationRefusal::Invalid)
}

/// The fault a sensor error stands for.
fn sensor_fault<E: Diagnose>(error: &mprls::Error<E>) -> Fault {
    match error {
        mprls::Error::I2c(e) => match e.diagnosis() {
            Diagnosis::Missing => Fault::SENSOR_MISSING,
            Diagnosis::MuxMismatch => Fault::MUX_MISMATCH,
            Diagnosis::BusStuck => Fault::BUS_STUCK,
            Diagnosis::Bus => Fault::BUS_ERROR,
        },
        mprls::Error::NotPowered(_)
        | mprls::Error::MemoryIntegrity(_)
        | mprls::Error::MathSaturation(_) => Fault::SENSOR_ERROR,
        mprls::Error::Busy(_) | mprls::Error::Timeout => Fault::SENSOR_TIMEOUT,
    }
}

impl<S, U, A, L, const N: usize> Device<S, U, A, L, N>
where
    S: I2c,
    S::Error: Diagnose,
    U: Read + Write + ReadReady + WriteReady,
    A: OutputPin,
    L: OutputPin,
{
    /// Takes the rig's parts; `calibration` is the compiled-in default
    /// (postcard `Calibration<f32>`), replaced by an upload. The alarm is
    /// raised from this moment until a cycle proves it safe.
    pub fn new(
        sensors: [Mprls<S>; N],
        serial: U,
        output: AlarmOutput<A, L>,
        config: DeviceConfig<N>,
        calibration: &[u8],
    ) -> Self {
        let mut device = Self {
            sensors: sensors.map(|device| Sensor {
                device,
                conversion: None,
                result: None,
            }),
            tmcl: Tmcl::new(serial, config.pump_timeout_us),
            poller: PositionPoller::new(config.module_address, config.motors),
            pump_failed: [false; N],
            marker_failed: false,
            output,
            latch: AlarmLatch::default(),
            link: Link::default(),
            estimator: None,
            calibration_source: CalibrationSource::None,
            zeroing: AmbientZeroing::default(),
            history: History::default(),
            filter: Filter::default(),
            upload: UploadAssembler::new(),
            staging: Calibration::empty([f32::NAN; 2]),
            config,
            streaming: false,
            seq: 0,
            cycle_start_us: None,
            now_us: 0,
            reported: Fault::empty(),
        };
        match load_calibration(calibration, N, &mut device.staging, &mut device.estimator) {
            Ok(()) => device.calibration_source = CalibrationSource::CompiledIn,
            Err(e) => device.log(
                LogLevel::Error,
                format_args!("compiled-in calibration refused: {e}"),
            ),
        }
        // A host still listening from before a reset sees the restart.
        device.hello();
        device
    }

    /// Does what is due now: host messages, pump exchanges, sensor reads
    /// and restarts, and, once every sensor has reported, the cycle.
    pub fn poll<C: Clock, P>(&mut self, clock: &C, host: &mut P) -> Option<Cycle>
    where
        P: Read + ReadReady + Write + WriteReady,
    {
        let now = clock.now_us();
        self.now_us = now;
        while let Some(message) = self.link.poll_message(host) {
            self.handle(message);
        }
        match self.poller.step(&mut self.tmcl, now) {
            Ok(Some(pump)) => {
                if let Some(f) = self.pump_failed.get_mut(pump) {
                    *f = false;
                }
                // A position is published only while the marker stands.
                self.marker_failed = false;
            }
            Ok(None) => {}
            Err(e) => match self.pump_failed.get_mut(e.pump) {
                Some(f) => *f = true,
                // One past the last pump: the reset marker's own exchange.
                None => self.marker_failed = true,
            },
        }
        for sensor in &mut self.sensors {
            poll_sensor(sensor, clock, self.config.sensor_timing);
        }
        let now = clock.now_us();
        let elapsed = now.saturating_sub(*self.cycle_start_us.get_or_insert(now));
        let all_reported = self.sensors.iter().all(|s| s.result.is_some());
        let min_cycle = self.config.sensor_timing.ready_after_us;
        let cycle = if (all_reported && elapsed >= min_cycle) || elapsed >= self.config.max_cycle_us
        {
            Some(self.finish_cycle(now))
        } else {
            None
        };
        self.link.flush(host);
        cycle
    }

    /// Ends the cycle: reading, estimate, alarm, frame.
    fn finish_cycle(&mut self, now: u64) -> Cycle {
        let elapsed_us = self
            .cycle_start_us
            .map_or(0, |start| now.saturating_sub(start));
        self.cycle_start_us = Some(now);
        let mut reading = Reading::default();
        let faults = self.config.latched_faults
            | self.take_pressures(&mut reading)
            | self.take_volumes(now, &mut reading);
        let elapsed_us = u32::try_from(elapsed_us).unwrap_or(u32::MAX);
        let (mut estimate, faults) = self.estimate(&reading, faults, elapsed_us);
        // Filtered after the step, before the latch; a device fault is
        // never smoothed (the next cycle starts the filter again).
        if faults.is_empty() {
            self.filter
                .apply(&self.config.settings, elapsed_us, &mut estimate);
        } else {
            self.filter.reset();
        }
        let verdict = estimate.alarm || !faults.is_empty();
        let alarm = self
            .latch
            .update(verdict, estimate.tip_mm, &self.config.settings);
        self.output.set(alarm);
        self.report_faults(now, faults, status_word(estimate.status, faults));
        let mut cycle = Cycle {
            seq: self.seq,
            t_us: now,
            reading,
            estimate,
            faults,
            alarm,
            sent: false,
        };
        if self.streaming {
            let frame = cycle.frame(N, self.link.dropped());
            cycle.sent = self.link.send(&DeviceMessage::Estimate(frame));
        }
        self.seq = self.seq.wrapping_add(1);
        cycle
    }

    /// This cycle's pressures into `reading`; the faults of the sensors
    /// that gave none.
    fn take_pressures(&mut self, reading: &mut Reading<f32>) -> Fault {
        let mut faults = Fault::empty();
        let slots = reading.pressures_kpa.iter_mut();
        for (sensor, p) in self.sensors.iter_mut().zip(slots) {
            match sensor.result.take() {
                Some(Ok(kpa)) => *p = kpa,
                Some(Err(fault)) => faults |= fault,
                None => faults |= Fault::SENSOR_TIMEOUT,
            }
        }
        faults
    }

    /// The pumps' last positions as volumes into `reading`; the faults of
    /// those whose position is old, refused or no longer referenced.
    fn take_volumes(&self, now: u64, reading: &mut Reading<f32>) -> Fault {
        let mut faults = Fault::empty();
        if self.poller.pump_reset() {
            faults |= Fault::PUMP_RESET;
        }
        if self.marker_failed {
            faults |= Fault::PUMP_ERROR;
        }
        let pumps = self.poller.positions().iter().zip(&self.config.syringes);
        let pumps = pumps
            .zip(&self.pump_failed)
            .zip(reading.volumes_ul.iter_mut());
        for (((position, syringe), &failed), volume) in pumps {
            if let Some(p) = position {
                *volume = syringe.volume_ul(p.microsteps);
            }
            let age_ok = |p: &crate::tmcl::Position| {
                now.saturating_sub(p.read_at_us) <= self.config.pump_max_age_us
            };
            if !position.as_ref().is_some_and(age_ok) {
                faults |= Fault::PUMP_STALE;
            }
            if failed {
                faults |= Fault::PUMP_ERROR;
            }
        }
        faults
    }

    /// The estimate of `reading` (ambient taken while the rig starts at
    /// zero volume, hysteresis where the volumes moved lately) with the
    /// plausibility flags of the readings so far, and
    /// the faults with the calibration's; `elapsed_us` since the reading
    /// before (the branches' time).
    fn estimate(
        &mut self,
        reading: &Reading<f32>,
        faults: Fault,
        elapsed_us: u32,
    ) -> (Estimate<f32>, Fault) {
        let Some(estimator) = &mut self.estimator else {
            return (
                Estimate::unknown(Status::empty()),
                faults | Fault::NO_CALIBRATION,
            );
        };
        if self.config.zero_on_start && self.zeroing.push(estimator.calibration(), reading) {
            let ambient = self.zeroing.ambient_kpa(estimator.calibration());
            estimator.set_ambient_kpa(&ambient);
        }
        let settings = &self.config.settings;
        let estimate = self.history.step(estimator, settings, reading, elapsed_us);
        (estimate, faults)
    }

    /// Tells the host when the set of faults changes.
    fn report_faults(&mut self, now: u64, faults: Fault, status: u32) {
        if faults == self.reported {
            return;
        }
        let (raised, cleared) = (faults - self.reported, self.reported - faults);
        self.link.send(&DeviceMessage::Fault {
            t_us: now,
            raised: raised.bits(),
            cleared: cleared.bits(),
            status,
        });
        self.reported = faults;
    }

    fn handle(&mut self, message: HostMessage) {
        match message {
            HostMessage::Hello => self.hello(),
            HostMessage::Ping { nonce } => {
                self.link.send(&DeviceMessage::Pong { nonce });
            }
            HostMessage::StartStream => self.streaming = true,
            HostMessage::StopStream => self.streaming = false,
            HostMessage::SetSettings(s) => self.apply_settings(&s),
            HostMessage::CalibrationBegin { total_len, crc32 } => {
                if let Err(reason) = self.upload.begin(total_len, crc32) {
                    self.link
                        .send(&DeviceMessage::CalibrationRefused { reason });
                }
            }
            HostMessage::CalibrationChunk { offset, data } => {
                if let Err(reason) = self.upload.chunk(offset, &data) {
                    self.link
                        .send(&DeviceMessage::CalibrationRefused { reason });
                }
            }
            HostMessage::CalibrationCommit => self.commit_upload(),
            HostMessage::RereferencePumps => {
                self.poller.rereference();
                self.log(
                    LogLevel::Info,
                    format_args!("pumps re-referenced: positions count from here"),
                );
                self.link.send(&DeviceMessage::PumpsRereferenced);
            }
        }
    }

    /// Takes the host's settings, or refuses them whole with the reason.
    fn apply_settings(&mut self, settings: &Settings<f32>) {
        match settings.validate() {
            Ok(()) => {
                self.config.settings = *settings;
                self.link.send(&DeviceMessage::SettingsAck);
                self.send_state();
            }
            Err(refusal) => {
                let mut detail = String::new();
                // Truncated to fit: the reason's start says enough.
                let _ = write!(Truncating(&mut detail), "{refusal}");
                self.link.send(&DeviceMessage::SettingsRefused { detail });
            }
        }
    }

    fn commit_upload(&mut self) {
        // Keep the ambient found at start; it belongs to the sensors.
        let ambient = match &self.estimator {
            Some(old) if !self.zeroing.is_leading() => {
                Some(self.zeroing.ambient_kpa(old.calibration()))
            }
            _ => None,
        };
        let result = self
            .upload
            .commit()
            .map(|blob| load_calibration(blob, N, &mut self.staging, &mut self.estimator));
        let reply = match result {
            Err(reason) => DeviceMessage::CalibrationRefused { reason },
            Ok(Err(refusal)) => {
                let mut detail = String::new();
                // Truncated to fit: the reason's start says enough.
                let _ = write!(Truncating(&mut detail), "{refusal}");
                let reason = match refusal {
                    CalibrationRefusal::Decode => RefuseReason::DecodeFailed,
                    _ => RefuseReason::InvalidCalibration(detail),
                };
                DeviceMessage::CalibrationRefused { reason }
            }
            Ok(Ok(())) => {
                if let (Some(estimator), Some(ambient)) = (&mut self.estimator, ambient) {
                    estimator.set_ambient_kpa(&ambient);
                }
                // Preloads learnt with the old calibration's curves are not the new one's.
                self.history = History::default();
                self.filter.reset();
                let id = self.calibration_id();
                self.calibration_source = CalibrationSource::Uploaded;
                self.log(LogLevel::Info, format_args!("calibration {id:08x} loaded"));
                self.link.send(&DeviceMessage::CalibrationAck { id });
                self.send_state();
                return;
            }
        };
        self.link.send(&reply);
    }

    fn hello(&mut self) {
        let mut firmware_version = String::new();
        let _ = firmware_version.push_str(env!("CARGO_PKG_VERSION"));
        self.link.send(&DeviceMessage::Hello(Hello {
            protocol_version: PROTOCOL_VERSION,
            firmware_version,
            calibration_id: self.calibration_id(),
            n_actuators: u8::try_from(N).unwrap_or(u8::MAX),
        }));
        self.send_state();
    }

    /// Tells the host what the device runs with.
    fn send_state(&mut self) {
        self.link.send(&DeviceMessage::State(DeviceState {
            t_us: self.now_us,
            settings: self.config.settings,
            calibration_id: self.calibration_id(),
            calibration_source: self.calibration_source,
            reset_cause: self.config.reset_cause,
        }));
    }

    fn calibration_id(&self) -> u32 {
        self.estimator.as_ref().map_or(0, |e| e.calibration().id)
    }

    /// Queues a log line for the host (truncated to fit).
    pub fn log(&mut self, level: LogLevel, args: core::fmt::Arguments) {
        let mut text = String::new();
        let _ = Truncating(&mut text).write_fmt(args);
        self.link.send(&DeviceMessage::Log {
            t_us: self.now_us,
            level,
            text,
        });
    }

    /// The calibration in use, if any.
    pub fn calibration(&self) -> Option<&Calibration<f32>> {
        self.estimator.as_ref().map(|e| e.calibration())
    }

    /// The configuration in use, with the host's last accepted settings.
    pub fn config(&self) -> &DeviceConfig<N> {
        &self.config
    }

    /// Messages the host did not take in time, since start.
    pub fn frames_dropped(&self) -> u32 {
        self.link.dropped()
    }

    /// Gives the parts back.
    pub fn release(self) -> ([Mprls<S>; N], U, AlarmOutput<A, L>) {
        (
            self.sensors.map(|s| s.device),
            self.tmcl.release(),
            self.output,
        )
    }
}

/// Moves one sensor on: reads a finished conversion and starts the next at
/// once; a missing sensor is tried again once per cycle.
fn poll_sensor<S: I2c<Error: Diagnose>, C: Clock>(
    sensor: &mut Sensor<S>,
    clock: &C,
    timing: mprls::Timing,
) {
    if sensor.result.is_some() {
        // Reported this cycle; its next conversion (if any) belongs to the next.
        return;
    }
    if let Some(conversion) = &sensor.conversion {
        let Poll::Ready(result) = conversion.poll(&mut sensor.device, clock, None) else {
            return;
        };
        sensor.result = Some(result.map(|s| s.pressure_kpa).map_err(|e| sensor_fault(&e)));
    }
    match Conversion::start(&mut sensor.device, clock, timing) {
        Ok(conversion) => sensor.conversion = Some(conversion),
        Err(e) => {
            sensor.conversion = None;
            // A sensor that was read but will not restart reports its reading
            // now and its absence next cycle.
            sensor.result.get_or_insert(Err(sensor_fault(&e)));
        }
    }
}

/// Writes into a fixed string, dropping what does not fit.
struct Truncating<'a, const N: usize>(&'a mut String<N>);

impl<const N: usize> core::fmt::Write for Truncating<'_, N> {
    fn write_str(&mut self, s: &str) -> core::fmt::Result {
        for c in s.chars() {
            if self.0.push(c).is_err() {
                break;
            }
        }
        Ok(())
    }
}
