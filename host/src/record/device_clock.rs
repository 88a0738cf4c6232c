//! The device's time put on the host's clock, for the ROS 2 recording's
//! stamps: a ROS user lines the estimates up with the rest of a lab's bag
//! (robot commands, cameras, a reference F/T sensor) by the host's clock,
//! while the device's own clock spaces the samples as they were taken
//! (USB hands them over in bursts).
//!
//! The first estimate frame of a device boot anchors the boot: its host
//! receive time minus its device time is the host time of that boot's
//! device time 0, and every stamp of the boot is that plus the message's
//! device time. A device time that goes back is a restart: the next frame
//! anchors anew. An anchor is moved forward, if need be, so that the boot's
//! first stamp is not before the last one. Messages before a boot's first
//! frame, and those without a device time (`Hello`), are stamped with their
//! receive time. Stamps never go backwards, even if the host's clock is
//! stepped back: a stamp is never before the one before it.
//!
//! Within a boot the stamps are late by the first frame's link latency
//! (about a millisecond on USB), and drift with the device's crystal
//! against the host's clock (tens of ppm: a few ms an hour).

/// Maps device times (µs since boot) to host times (ns since the Unix epoch).
#[derive(Debug, Clone, Default)]
pub struct DeviceClock {
    /// Host time of this boot's device time 0, once a frame has anchored it.
    origin_ns: Option<u64>,
    last_device_us: Option<u64>,
    last_stamp_ns: Option<u64>,
}

impl DeviceClock {
    /// A clock that has seen nothing.
    pub fn new() -> Self {
        Self::default()
    }

    /// The stamp of an estimate frame taken at device time `t_us`,
    /// received at `received_ns` on the host's clock.
    pub fn frame(&mut self, t_us: u64, received_ns: u64) -> u64 {
        self.stamp(Some(t_us), received_ns, true)
    }

    /// The stamp of another message, with its device time if it has one.
    pub fn other(&mut self, device_us: Option<u64>, received_ns: u64) -> u64 {
        self.stamp(device_us, received_ns, false)
    }

    fn stamp(&mut self, device_us: Option<u64>, received_ns: u64, anchors: bool) -> u64 {
        let last = self.last_stamp_ns.unwrap_or(0);
        let mut stamp = received_ns;
        if let Some(t_us) = device_us {
            let t_ns = t_us.saturating_mul(1000);
            if self.last_device_us.is_some_and(|before| t_us < before) {
                self.origin_ns = None;
            }
            self.last_device_us = Some(t_us);
            if anchors && self.origin_ns.is_none() {
                let origin = received_ns.saturating_sub(t_ns);
                self.origin_ns = Some(origin.max(last.saturating_sub(t_ns)));
            }
            if let Some(origin) = self.origin_ns {
                stamp = origin.saturating_add(t_ns);
            }
        }
        let stamp = stamp.max(last);
        self.last_stamp_ns = Some(stamp);
        stamp
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    const S: u64 = 1_000_000_000;
    const HOST: u64 = 1_700_000_000 * S;

    #[test]
    fn a_boot_is_anchored_on_its_first_frame_and_spaced_by_device_time() {
        let mut clock = DeviceClock::new();
        assert_eq!(
            clock.other(None, HOST),
            HOST,
            "no device time: receive time"
        );
        // The boot's state, before any frame, with a device time not yet
        // anchored (the firmware's first is 0, before it reads its clock).
        assert_eq!(clock.other(Some(0), HOST + 1_000), HOST + 1_000);
        assert_eq!(clock.frame(5_000_000, HOST + 2_000), HOST + 2_000);
        // Held up in a burst: stamped as sampled, whatever the delay.
        assert_eq!(clock.frame(5_005_000, HOST + 9 * S), HOST + 5_002_000);
        assert_eq!(clock.frame(5_010_000, HOST + 9 * S), HOST + 10_002_000);
        // A fault event of the same cycle, a log line later on.
        assert_eq!(
            clock.other(Some(5_010_000), HOST + 9 * S),
            HOST + 10_002_000
        );
        assert_eq!(
            clock.other(Some(5_020_000), HOST + 9 * S),
            HOST + 20_002_000
        );
        assert_eq!(clock.other(None, HOST + 10 * S), HOST + 10 * S);
    }

    #[test]
    fn a_restart_re_anchors_and_stamps_never_go_back() {
        let mut clock = DeviceClock::new();
        clock.frame(1_000_000, HOST);
        assert_eq!(clock.frame(3_000_000, HOST + 2 * S), HOST + 2 * S);
        // Rebooted: its state at time 0, its first frame at 0.1 s.
        assert_eq!(clock.other(Some(0), HOST + 2 * S + 50), HOST + 2 * S + 50);
        assert_eq!(clock.frame(100_000, HOST + 3 * S), HOST + 3 * S);
        assert_eq!(
            clock.frame(200_000, HOST + 3 * S),
            HOST + 3 * S + 100_000_000
        );

        // A device clock running ahead of the host's: the next boot's anchor
        // would put its first frame before the last stamp, and is moved up.
        let mut fast = DeviceClock::new();
        fast.frame(0, HOST);
        let last = fast.frame(10_000_000, HOST + 9 * S);
        assert_eq!(last, HOST + 10 * S);
        assert_eq!(fast.frame(0, HOST + 9 * S + 1), last);
        assert_eq!(fast.frame(1_000, HOST + 9 * S + 2), last + 1_000_000);

        // The host's clock stepped back: stamps stay where they were.
        assert_eq!(fast.other(None, HOST), last + 1_000_000);
    }
}
