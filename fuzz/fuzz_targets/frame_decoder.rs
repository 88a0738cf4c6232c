//! Host side: the device's byte stream, cut anywhere, through the frame
//! decoder and the monitor's session. Every frame is counted once, and a
//! decoded message re-encodes into a frame that decodes to the same bytes.
#![no_main]

use std::time::Instant;

use libfuzzer_sys::fuzz_target;
use otosense::link::Session;
use protocol::{Decoder, DeviceMessage, MAX_DEVICE_FRAME_LEN, encode};

type HostDecoder = Decoder<DeviceMessage, MAX_DEVICE_FRAME_LEN>;

fuzz_target!(|data: &[u8]| {
    let Some((&step, stream)) = data.split_first() else {
        return;
    };
    let mut decoder = HostDecoder::new();
    let mut session = Session::new();
    let now = Instant::now();
    let mut frames = 0u64;
    for piece in stream.chunks(usize::from(step).max(1)) {
        for result in decoder.push(piece) {
            frames += 1;
            if let Ok(message) = result {
                let mut first = [0u8; MAX_DEVICE_FRAME_LEN];
                let frame = encode(&message, &mut first).expect("a decoded message fits a frame");
                let mut again = HostDecoder::new();
                let back: Vec<_> = again.push(frame).collect();
                let [Ok(back)] = back.as_slice() else {
                    panic!("a re-encoded frame does not decode: {back:?}");
                };
                let mut second = [0u8; MAX_DEVICE_FRAME_LEN];
                let twice = encode(back, &mut second).expect("fits");
                assert_eq!(frame, twice);
            }
        }
        session.push(piece, now);
    }
    let s = decoder.stats();
    let counted = [
        s.frames_ok,
        s.cobs_errors,
        s.crc_errors,
        s.overlong,
        s.decode_errors,
    ]
    .iter()
    .map(|&n| u64::from(n))
    .sum::<u64>();
    assert_eq!(counted, frames);
    assert_eq!(session.state.link.decoder, s);
});
