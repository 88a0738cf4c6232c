//! The pump controller's replies: the TMCL codec on any 9 bytes, and the
//! client and position poller on a line that answers with any bytes.
#![no_main]

use std::convert::Infallible;

use firmware::tmcl::{FRAME_LEN, PositionPoller, Reply, Request, Tmcl};
use libfuzzer_sys::fuzz_target;

/// A serial line whose every byte received comes from the input.
struct Line<'a> {
    replies: &'a [u8],
}

impl embedded_io::ErrorType for Line<'_> {
    type Error = Infallible;
}

impl embedded_io::Read for Line<'_> {
    fn read(&mut self, buf: &mut [u8]) -> Result<usize, Infallible> {
        let n = buf.len().min(self.replies.len()).min(3);
        let (now, later) = self.replies.split_at(n);
        buf[..n].copy_from_slice(now);
        self.replies = later;
        Ok(n)
    }
}

impl embedded_io::ReadReady for Line<'_> {
    fn read_ready(&mut self) -> Result<bool, Infallible> {
        Ok(!self.replies.is_empty())
    }
}

impl embedded_io::Write for Line<'_> {
    fn write(&mut self, buf: &[u8]) -> Result<usize, Infallible> {
        Ok(buf.len())
    }
    fn flush(&mut self) -> Result<(), Infallible> {
        Ok(())
    }
}

impl embedded_io::WriteReady for Line<'_> {
    fn write_ready(&mut self) -> Result<bool, Infallible> {
        Ok(true)
    }
}

fuzz_target!(|data: &[u8]| {
    for bytes in data.chunks_exact(FRAME_LEN) {
        let frame: [u8; FRAME_LEN] = bytes.try_into().expect("chunks are FRAME_LEN long");
        if let Ok(reply) = Reply::parse(&frame) {
            assert_eq!(reply.to_bytes(), frame);
        }
        if let Ok(request) = Request::from_bytes(&frame) {
            assert_eq!(request.to_bytes(), frame);
        }
        let request = Request::gap(1, frame[0] % 6, 1);
        if let Ok(reply) = Reply::parse_for(&request, 2, &frame) {
            assert_eq!((reply.module_address, reply.command), (1, request.command));
        }
    }
    let mut tmcl = Tmcl::new(Line { replies: data }, 5_000);
    let mut poller = PositionPoller::<6>::new(1, [0, 1, 2, 3, 4, 5]);
    let mut now_us = 0;
    for _ in 0..data.len() + 64 {
        now_us += 700;
        let _ = poller.step(&mut tmcl, now_us);
    }
    for pump in 0..6 {
        if let Some(p) = poller.position(pump) {
            assert!(p.read_at_us <= now_us);
        }
    }
});
