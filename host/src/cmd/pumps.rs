//! `otosense pumps rereference`: after the pump controller restarted (the
//! device's `pump_reset`, latched), and the operator has driven every
//! plunger to its reference and set the actual positions to 0 there, the
//! device counts positions from now and the fault clears.

use std::{io::Write, time::Instant};

use protocol::{DeviceMessage, HostMessage};

use crate::{error::Result, link::exchange::Exchange};

/// Runs `pumps rereference` and waits for the device's word.
pub fn rereference(port: Option<&str>, baud: u32) -> Result<()> {
    let started = Instant::now();
    let mut device = Exchange::open(port, baud)?;
    device.send(&HostMessage::RereferencePumps)?;
    match device.answer(|m| matches!(m, DeviceMessage::PumpsRereferenced))? {
        Some(_) => {
            let _ = writeln!(
                std::io::stdout(),
                "pumps re-referenced on {}: positions count from here ({:.2} s)",
                device.path(),
                started.elapsed().as_secs_f64()
            );
            Ok(())
        }
        None => Err(device.silent("the re-referencing")),
    }
}
