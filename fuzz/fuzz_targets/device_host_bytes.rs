//! The device's handling of what the host sends: the frame decoder, the
//! message handling and the upload assembly, driven through the device
//! loop on the virtual rig. The input is a list of steps: raw bytes, a
//! message (postcard, framed here so that it gets past the CRC), an upload
//! of a blob (begin, chunks, commit, with a good CRC), or time passing.
//! Whatever comes, the loop runs, and every frame it sends decodes.
#![no_main]

use std::cell::RefCell;

use libfuzzer_sys::fuzz_target;
use protocol::{
    Decoder, DeviceMessage, HostMessage, MAX_DEVICE_FRAME_LEN, MAX_HOST_FRAME_LEN, encode,
    upload_messages,
};
use virtual_rig::{MemoryPort, Rig, Script};

/// Bytes the host end holds before the device's writes stop.
const PORT_CAPACITY: usize = 1 << 16;

thread_local! {
    /// One rig for the whole run: restarted for each input, so each starts
    /// from boot (building a rig leaks its mux, for the device's lifetime).
    static RIG: RefCell<Rig<6>> = RefCell::new(rig());
}

fn rig() -> Rig<6> {
    let text = include_str!("../../data/sample/calibration.toml");
    let calibration = calfile::parse(text)
        .expect("the sample calibration")
        .calibration()
        .clone();
    Rig::new(calibration.clone(), &calibration, Script::default(), |_| {}).expect("a rig")
}

/// The rig, and the host's end of its link.
struct Bench<'a> {
    rig: &'a mut Rig<6>,
    host: MemoryPort,
    device: MemoryPort,
    decoder: Decoder<DeviceMessage, MAX_DEVICE_FRAME_LEN>,
}

impl Bench<'_> {
    /// Runs the loop until it has read what was sent (or a while).
    fn run(&mut self, extra_us: u64) {
        let end = firmware::Clock::now_us(self.rig.time()) + extra_us;
        for _ in 0..256 {
            let _ = self.rig.poll(&mut self.device);
            self.rig.time().advance_us(500);
            self.drain();
            let now = firmware::Clock::now_us(self.rig.time());
            if now >= end && !embedded_io::ReadReady::read_ready(&mut self.device).unwrap_or(false)
            {
                break;
            }
        }
    }

    /// Every frame the device sent decodes.
    fn drain(&mut self) {
        for result in self.decoder.push(&self.host.take()) {
            assert!(result.is_ok(), "the device sent a bad frame: {result:?}");
        }
    }

    fn send(&mut self, message: &HostMessage) {
        let mut buf = [0u8; MAX_HOST_FRAME_LEN];
        if let Ok(frame) = encode(message, &mut buf) {
            self.host.send(frame);
        }
        self.run(0);
    }
}

fuzz_target!(|data: &[u8]| {
    RIG.with_borrow_mut(|rig| {
        rig.reset_device();
        let (host, device) = MemoryPort::pair(PORT_CAPACITY);
        let mut bench = Bench {
            rig,
            host,
            device,
            decoder: Decoder::new(),
        };
        let mut rest = data;
        while let Some((&op, after)) = rest.split_first() {
            rest = after;
            match op % 4 {
                0 => {
                    let n = rest.first().map_or(0, |&n| usize::from(n)) + 1;
                    let (bytes, after) = rest.split_at(n.min(rest.len()));
                    bench.host.send(bytes);
                    bench.run(0);
                    rest = after;
                }
                1 => match postcard::take_from_bytes::<HostMessage>(rest) {
                    Ok((message, after)) => {
                        bench.send(&message);
                        rest = after;
                    }
                    Err(_) => return,
                },
                2 => {
                    let [a, b, after @ ..] = rest else {
                        return;
                    };
                    let n = usize::from(u16::from_le_bytes([*a, *b]));
                    let (blob, after) = after.split_at(n.min(after.len()));
                    if let Ok(messages) = upload_messages(blob) {
                        for message in messages {
                            bench.send(&message);
                        }
                    }
                    rest = after;
                }
                _ => {
                    let dt_ms = rest.first().map_or(1, |&n| u64::from(n));
                    bench.run(dt_ms * 1000);
                    rest = rest.get(1..).unwrap_or_default();
                }
            }
        }
        bench.run(20_000);
    });
});
