//! `otosense demo`: the virtual rig and the monitor together, the whole
//! system with no hardware: the firmware's loop on a simulated robot,
//! streaming over a pseudo-terminal to the live dashboard.

use std::{
    sync::{
        Arc,
        atomic::{AtomicBool, Ordering},
    },
    time::Duration,
};

use crate::{
    cmd::{
        monitor,
        sim::{self, SimOptions},
    },
    error::{Error, Result},
    pty::PtyPort,
};

/// Runs the rig in a thread and the monitor on its pseudo-terminal until
/// the monitor ends (Ctrl-C, `q`, or `duration`).
pub fn run(sim: SimOptions, mut monitor_options: monitor::Options) -> Result<()> {
    let pty = PtyPort::open()?;
    monitor_options.port = Some(pty.path().display().to_string());
    let stop = Arc::new(AtomicBool::new(false));
    let rig_stop = stop.clone();
    let rig = std::thread::spawn(move || sim::run_on(&sim, pty, &rig_stop));
    // Give the rig a moment to build before the monitor opens the port.
    std::thread::sleep(Duration::from_millis(50));
    let watched = monitor::run(&monitor_options);
    stop.store(true, Ordering::Relaxed);
    let ran = rig
        .join()
        .map_err(|_| Error::Device("the virtual rig stopped unexpectedly".into()))?;
    watched.and(ran.map(drop))
}
