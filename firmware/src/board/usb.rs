//! USB CDC serial to the host, full speed, as the Teensy's own 16C0:0483 so
//! that `otosense monitor` finds it, and the `embedded-io` port over it that
//! the device loop's host link takes.
//!
//! The port never blocks: when the host is not reading, usbd-serial's
//! buffer fills, writes take nothing, and the link drops whole frames and
//! counts them (the host sees the gap in the sequence numbers); the alarm
//! does not depend on USB at all.

use embedded_io::{ErrorKind, ErrorType, Read, ReadReady, Write, WriteReady};
use teensy4_bsp::usbd::{self, BusAdapter, EndpointMemory, EndpointState, Speed};
use usb_device::{
    LangID, UsbError,
    bus::UsbBusAllocator,
    device::{StringDescriptors, UsbDevice, UsbDeviceBuilder, UsbDeviceState, UsbVidPid},
};
use usbd_serial::SerialPort;

/// PJRC's USB serial identity, which the host looks for.
pub const VID_PID: UsbVidPid = UsbVidPid(0x16C0, 0x0483);
const MANUFACTURER: &str = "otosense";
const PRODUCT: &str = "otosense rig (Teensy 4.0)";

/// Endpoint buffers, shared by all endpoints (CDC uses three).
static EP_MEMORY: EndpointMemory<1024> = EndpointMemory::new();
static EP_STATE: EndpointState = EndpointState::max_endpoints();

/// USB1 as a full-speed bus (12 Mbit/s): ample for 200 frames a second,
/// and the speed usb-device's classes and every host support best.
pub fn bus(usb: usbd::Instances<1>) -> UsbBusAllocator<BusAdapter> {
    UsbBusAllocator::new(BusAdapter::with_speed(
        usb,
        &EP_MEMORY,
        &EP_STATE,
        Speed::LowFull,
    ))
}

/// The USB device and its one serial port.
pub struct Usb<'a> {
    device: UsbDevice<'a, BusAdapter>,
    port: HostPort<'a>,
}

impl<'a> Usb<'a> {
    /// Describes the device; it enumerates once the loop polls it.
    pub fn new(bus: &'a UsbBusAllocator<BusAdapter>) -> Self {
        let serial = SerialPort::new(bus);
        let strings = StringDescriptors::new(LangID::EN_US)
            .manufacturer(MANUFACTURER)
            .product(PRODUCT);
        let device = UsbDeviceBuilder::new(bus, VID_PID)
            .strings(&[strings])
            .expect("one language of strings fits")
            .device_class(usbd_serial::USB_CLASS_CDC)
            .build();
        Self {
            device,
            port: HostPort {
                serial,
                configured: false,
            },
        }
    }

    /// Answers the host (enumeration, packets) and hands out the port.
    /// imxrt-usbd needs `configure` once per configuration by the host.
    pub fn poll(&mut self) -> &mut HostPort<'a> {
        self.device.poll(&mut [&mut self.port.serial]);
        let configured = self.device.state() == UsbDeviceState::Configured;
        if configured && !self.port.configured {
            self.device.bus().configure();
        }
        self.port.configured = configured;
        &mut self.port
    }
}

/// The serial port as `embedded-io`: `WouldBlock` is 0 bytes, and nothing
/// moves before the host has configured the device.
pub struct HostPort<'a> {
    serial: SerialPort<'a, BusAdapter>,
    configured: bool,
}

/// 0 bytes for "not now", the count otherwise; any other refusal of
/// usb-device is an error (the link counts them).
fn nonblocking(result: Result<usize, UsbError>) -> Result<usize, ErrorKind> {
    match result {
        Ok(n) => Ok(n),
        Err(UsbError::WouldBlock) => Ok(0),
        Err(_) => Err(ErrorKind::Other),
    }
}

impl ErrorType for HostPort<'_> {
    type Error = ErrorKind;
}

impl ReadReady for HostPort<'_> {
    /// usbd-serial cannot say how much it holds; `read` returns 0 if nothing.
    fn read_ready(&mut self) -> Result<bool, ErrorKind> {
        Ok(self.configured)
    }
}

impl Read for HostPort<'_> {
    fn read(&mut self, buf: &mut [u8]) -> Result<usize, ErrorKind> {
        if !self.configured {
            return Ok(0);
        }
        nonblocking(self.serial.read(buf))
    }
}

impl WriteReady for HostPort<'_> {
    fn write_ready(&mut self) -> Result<bool, ErrorKind> {
        Ok(self.configured)
    }
}

impl Write for HostPort<'_> {
    fn write(&mut self, buf: &[u8]) -> Result<usize, ErrorKind> {
        if !self.configured {
            return Ok(0);
        }
        nonblocking(self.serial.write(buf))
    }

    /// Hands the endpoint what it takes now; never waits for the host.
    fn flush(&mut self) -> Result<(), ErrorKind> {
        nonblocking(self.serial.flush().map(|()| 0)).map(|_| ())
    }
}
