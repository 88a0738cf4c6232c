//! The whole virtual rig: the firmware's [`Device`] wired to the simulated
//! parts, exactly as the board wires it to the real ones.

use std::{
    cell::{Cell, RefCell},
    rc::Rc,
};

use embedded_io::{Read, ReadReady, Write, WriteReady};
use estimator_core::{Calibration, Estimator};
use firmware::{
    Cycle, Device, DeviceConfig,
    alarm::AlarmOutput,
    mprls::{self, Mprls},
    mux::{Channel, Tca9548a},
    tmcl::SyringeGeometry,
};

use crate::{
    SimPin, SimTime,
    plant::{Plant, Script, TruthSample},
    pumps::{PumpFaults, SimTmcm},
    sensors::{BusFaults, MUX_ADDRESS, SensorFaults, SimBus},
};

/// The rig's syringes: a 1 mL syringe of 4.61 mm bore on a 0.5 mm lead
/// screw, 200 steps × 256 microsteps per turn.
pub fn syringe() -> SyringeGeometry {
    SyringeGeometry::from_mechanics(4.61, 0.5, 200, 256)
}

type Sensor = Channel<'static, SimBus>;

/// Injects faults into a running rig.
#[derive(Clone)]
pub struct Injector {
    sensors: Rc<RefCell<Vec<SensorFaults>>>,
    bus: Rc<Cell<BusFaults>>,
    pumps: Rc<Cell<PumpFaults>>,
}

impl Injector {
    /// Changes sensor `i`'s faults (0-based); `false` if there is no such sensor.
    pub fn sensor(&self, i: usize, change: impl FnOnce(&mut SensorFaults)) -> bool {
        self.sensors.borrow_mut().get_mut(i).map(change).is_some()
    }

    /// Changes the mux's and the bus's faults.
    pub fn bus(&self, change: impl FnOnce(&mut BusFaults)) {
        let mut f = self.bus.get();
        change(&mut f);
        self.bus.set(f);
    }

    /// Changes the pump controller's faults.
    pub fn pumps(&self, change: impl FnOnce(&mut PumpFaults)) {
        let mut f = self.pumps.get();
        change(&mut f);
        self.pumps.set(f);
    }
}

/// A robot of `N` actuators on the virtual rig.
pub struct Rig<const N: usize> {
    device: Device<Sensor, SimTmcm, SimPin, SimPin, N>,
    time: SimTime,
    plant: Rc<RefCell<Plant>>,
    injector: Injector,
    alarm_pin: SimPin,
    led: SimPin,
}

impl<const N: usize> Rig<N> {
    /// A rig whose robot really behaves as `truth` says, running a device
    /// that was given `calibration` (often the same). `config` adjusts the
    /// device; its syringes are the rig's.
    pub fn new(
        truth: Calibration<f64>,
        calibration: &Calibration<f64>,
        script: Script,
        config: impl FnOnce(&mut DeviceConfig<N>),
    ) -> Result<Self, String> {
        let values = [
            script.rest_s,
            script.inflate_s,
            script.deployed_fraction,
            script.preload_mn,
            script.translation_mm,
            script.rotation_deg,
            script.noise_kpa,
            script.offset_kpa,
        ];
        if !values.iter().all(|x| x.is_finite()) || script.noise_kpa < 0.0 || script.inflate_s < 0.0
        {
            return Err("the script's numbers must be finite, noise and inflation time ≥ 0".into());
        }
        let truth = Estimator::new(truth).map_err(|e| format!("the rig's robot: {e}"))?;
        if truth.len() != N {
            return Err(format!(
                "the robot has {} actuators, the rig {N}",
                truth.len()
            ));
        }
        let blob = postcard::to_stdvec(&calibration.cast::<f32>()).map_err(|e| e.to_string())?;
        let time = SimTime::default();
        let plant = Rc::new(RefCell::new(Plant::new(truth, script)));
        let injector = Injector {
            sensors: Rc::new(RefCell::new(vec![SensorFaults::default(); N])),
            bus: Rc::new(Cell::new(BusFaults::default())),
            pumps: Rc::new(Cell::new(PumpFaults::default())),
        };
        let bus = SimBus::new(
            time.clone(),
            plant.clone(),
            injector.sensors.clone(),
            injector.bus.clone(),
        );
        // The device borrows the mux's channels for as long as it runs: the
        // rig lives for the process (or the test), so the mux may too.
        let mux: &'static Tca9548a<SimBus> = Box::leak(Box::new(Tca9548a::new(bus, MUX_ADDRESS)));
        let sensors: [Mprls<Sensor>; N] = mux
            .channels()
            .map(|channel| Mprls::new(channel, mprls::DEFAULT_ADDRESS));
        let syringes = [syringe(); N];
        let tmcm = SimTmcm::new(
            time.clone(),
            plant.clone(),
            syringes.to_vec(),
            injector.pumps.clone(),
        );
        let mut device_config = DeviceConfig::new(syringes);
        config(&mut device_config);
        let (alarm_pin, led) = (SimPin::default(), SimPin::default());
        let output = AlarmOutput::new(alarm_pin.clone(), led.clone(), true);
        let device = Device::new(sensors, tmcm, output, device_config, &blob);
        Ok(Self {
            device,
            time,
            plant,
            injector,
            alarm_pin,
            led,
        })
    }

    /// One pass of the device loop at the current time.
    pub fn poll<P: Read + ReadReady + Write + WriteReady>(
        &mut self,
        host: &mut P,
    ) -> Option<Cycle> {
        self.device.poll(&self.time, host)
    }

    /// Runs the device loop for `duration_us`, polling every `step_us`.
    pub fn run<P: Read + ReadReady + Write + WriteReady>(
        &mut self,
        duration_us: u64,
        step_us: u64,
        host: &mut P,
    ) -> Vec<Cycle> {
        let end = firmware::Clock::now_us(&self.time) + duration_us;
        let mut cycles = Vec::new();
        while firmware::Clock::now_us(&self.time) < end {
            cycles.extend(self.poll(host));
            self.time.advance_us(step_us.max(1));
        }
        cycles
    }

    /// The simulated clock (advance it, or set it from a real one).
    pub fn time(&self) -> &SimTime {
        &self.time
    }

    /// The true state at `t_us`.
    pub fn truth(&self, t_us: u64) -> TruthSample {
        self.plant.borrow().truth(t_us as f64 * 1e-6)
    }

    /// Fault injection.
    pub fn injector(&self) -> &Injector {
        &self.injector
    }

    /// The alarm pin's level.
    pub fn alarm_pin_high(&self) -> bool {
        self.alarm_pin.is_high()
    }

    /// The on-board LED.
    pub fn led_on(&self) -> bool {
        self.led.is_high()
    }

    /// The device under test.
    pub fn device(&self) -> &Device<Sensor, SimTmcm, SimPin, SimPin, N> {
        &self.device
    }
}
