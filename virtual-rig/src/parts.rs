//! Small simulated parts: the clock, output pins, and a host port in memory.

use std::{
    cell::{Cell, RefCell},
    collections::VecDeque,
    convert::Infallible,
    rc::Rc,
    sync::{
        Arc,
        atomic::{AtomicU64, Ordering},
    },
};

/// Simulated time in µs, shared by the device and the simulated parts.
#[derive(Debug, Clone, Default)]
pub struct SimTime(Arc<AtomicU64>);

impl SimTime {
    /// Sets the time (never backwards).
    pub fn set_us(&self, t_us: u64) {
        self.0.fetch_max(t_us, Ordering::Relaxed);
    }

    /// Moves time on.
    pub fn advance_us(&self, dt_us: u64) {
        self.0.fetch_add(dt_us, Ordering::Relaxed);
    }
}

impl firmware::Clock for SimTime {
    fn now_us(&self) -> u64 {
        self.0.load(Ordering::Relaxed)
    }
}

/// An output pin whose level the test can see.
#[derive(Debug, Clone, Default)]
pub struct SimPin(Rc<Cell<bool>>);

impl SimPin {
    /// The pin's level (`true`: high).
    pub fn is_high(&self) -> bool {
        self.0.get()
    }
}

impl embedded_hal::digital::ErrorType for SimPin {
    type Error = Infallible;
}

impl embedded_hal::digital::OutputPin for SimPin {
    fn set_low(&mut self) -> Result<(), Infallible> {
        self.0.set(false);
        Ok(())
    }
    fn set_high(&mut self) -> Result<(), Infallible> {
        self.0.set(true);
        Ok(())
    }
}

/// One end of an in-memory byte link; the other end is its peer from
/// [`MemoryPort::pair`]. Writes stop when the peer holds `capacity` unread
/// bytes, as a USB CDC buffer does when the host stops reading.
#[derive(Debug, Clone)]
pub struct MemoryPort {
    rx: Rc<RefCell<VecDeque<u8>>>,
    tx: Rc<RefCell<VecDeque<u8>>>,
    capacity: usize,
}

impl MemoryPort {
    /// Two connected ends, each direction holding at most `capacity` bytes.
    pub fn pair(capacity: usize) -> (Self, Self) {
        let a = Rc::new(RefCell::new(VecDeque::new()));
        let b = Rc::new(RefCell::new(VecDeque::new()));
        (
            Self {
                rx: a.clone(),
                tx: b.clone(),
                capacity,
            },
            Self {
                rx: b,
                tx: a,
                capacity,
            },
        )
    }

    /// Everything received so far.
    pub fn take(&self) -> Vec<u8> {
        self.rx.borrow_mut().drain(..).collect()
    }

    /// Sends bytes to the peer (ignoring the capacity: a test's own writes).
    pub fn send(&self, bytes: &[u8]) {
        self.tx.borrow_mut().extend(bytes);
    }
}

impl embedded_io::ErrorType for MemoryPort {
    type Error = Infallible;
}

impl embedded_io::Read for MemoryPort {
    fn read(&mut self, buf: &mut [u8]) -> Result<usize, Infallible> {
        let mut rx = self.rx.borrow_mut();
        let n = buf.len().min(rx.len());
        for (slot, byte) in buf.iter_mut().zip(rx.drain(..n)) {
            *slot = byte;
        }
        Ok(n)
    }
}

impl embedded_io::ReadReady for MemoryPort {
    fn read_ready(&mut self) -> Result<bool, Infallible> {
        Ok(!self.rx.borrow().is_empty())
    }
}

impl embedded_io::Write for MemoryPort {
    fn write(&mut self, buf: &[u8]) -> Result<usize, Infallible> {
        let mut tx = self.tx.borrow_mut();
        let n = buf.len().min(self.capacity.saturating_sub(tx.len()));
        tx.extend(&buf[..n]);
        Ok(n)
    }
    fn flush(&mut self) -> Result<(), Infallible> {
        Ok(())
    }
}

impl embedded_io::WriteReady for MemoryPort {
    fn write_ready(&mut self) -> Result<bool, Infallible> {
        Ok(self.tx.borrow().len() < self.capacity)
    }
}
