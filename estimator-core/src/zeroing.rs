//! Ambient zeroing (docs/interfaces.md "Command line", `--zero auto`): while a recording
//! starts at zero volume, the mean pressure of each sensor is its ambient,
//! so that weather or a sensor offset since calibration does not read as force.

use crate::{MAX_ACTUATORS, Real, calibration::Calibration, estimate::Reading};

/// A volume below this share of an actuator's maximum counts as zero.
pub const ZERO_VOLUME_FRACTION: f64 = 0.01;
/// Fewer leading samples than this leave a sensor's ambient as calibrated.
pub const MIN_ZERO_SAMPLES: u32 = 10;

/// Averages each sensor's pressure over the leading zero-volume samples.
#[derive(Debug, Clone, Copy)]
pub struct AmbientZeroing<T: Real> {
    /// Each sensor's first pressure: deviations from it are small numbers,
    /// so that `f32` loses nothing over thousands of samples, and the result
    /// does not depend on which calibration is loaded.
    origin: [T; MAX_ACTUATORS],
    deviation_sum: [T; MAX_ACTUATORS],
    count: [u32; MAX_ACTUATORS],
    leading: bool,
}

impl<T: Real> Default for AmbientZeroing<T> {
    fn default() -> Self {
        Self {
            origin: [T::nan(); MAX_ACTUATORS],
            deviation_sum: [T::zero(); MAX_ACTUATORS],
            count: [0; MAX_ACTUATORS],
            leading: true,
        }
    }
}

impl<T: Real> AmbientZeroing<T> {
    /// Takes the next sample; returns whether the recording is still in its
    /// leading zero-volume block. Once a volume rises, later samples are
    /// ignored. A sample with a volume missing says nothing either way and
    /// is skipped (the device knows its pumps' positions only a few cycles
    /// after start); a missing pressure only skips that sensor.
    pub fn push(&mut self, calibration: &Calibration<T>, reading: &Reading<T>) -> bool {
        if !self.leading {
            return false;
        }
        let frac = T::of(ZERO_VOLUME_FRACTION);
        let volumes = calibration.actuators.iter().zip(&reading.volumes_ul);
        let mut known = true;
        for (a, &v) in volumes {
            if !v.is_finite() {
                known = false;
            } else if !(v.abs() < frac * a.max_volume_ul) {
                self.leading = false;
                return false;
            }
        }
        if !known {
            return true;
        }
        let [pmin, pmax] = calibration.sensor_range_kpa;
        let sensors = reading
            .pressures_kpa
            .iter()
            .take(calibration.actuators.len());
        let sums = self.deviation_sum.iter_mut().zip(self.count.iter_mut());
        for ((&p, origin), (sum, count)) in sensors.zip(self.origin.iter_mut()).zip(sums) {
            if p.is_finite() && p >= pmin && p <= pmax {
                if *count == 0 {
                    *origin = p;
                }
                *sum += p - *origin;
                *count += 1;
            }
        }
        true
    }

    /// Whether samples are still being taken.
    pub fn is_leading(&self) -> bool {
        self.leading
    }

    /// Per sensor: the mean leading pressure, or the calibrated ambient
    /// where fewer than [`MIN_ZERO_SAMPLES`] were seen.
    pub fn ambient_kpa(&self, calibration: &Calibration<T>) -> [T; MAX_ACTUATORS] {
        let mut out = [T::nan(); MAX_ACTUATORS];
        let taken = self.origin.iter().zip(&self.deviation_sum).zip(&self.count);
        for ((slot, a), ((&origin, &sum), &count)) in
            out.iter_mut().zip(&calibration.actuators).zip(taken)
        {
            *slot = if count >= MIN_ZERO_SAMPLES {
                origin + sum / T::of(f64::from(count))
            } else {
                a.ambient_kpa
            };
        }
        out
    }
}
