//! The device's frame decoder and upload assembler hold a fixed amount,
//! whatever comes (issue 11). The crate is `no_std` without `alloc`, so
//! nothing in it can allocate; these pin what the types hold and show that
//! endless input, garbage or zeros, changes nothing but the counters.

use protocol::{
    Decoder, DeviceMessage, HostMessage, MAX_DEVICE_FRAME_LEN, MAX_HOST_FRAME_LEN, RefuseReason,
    UploadAssembler, encode,
};

/// Bookkeeping beside a buffer: a length, a flag, five counters, an enum.
const OVERHEAD: usize = 64;

#[test]
fn the_decoders_are_their_buffer_and_a_few_counters() {
    let host = core::mem::size_of::<Decoder<DeviceMessage, MAX_DEVICE_FRAME_LEN>>();
    let device = core::mem::size_of::<Decoder<HostMessage, MAX_HOST_FRAME_LEN>>();
    assert!(host <= MAX_DEVICE_FRAME_LEN + OVERHEAD, "{host}");
    assert!(device <= MAX_HOST_FRAME_LEN + OVERHEAD, "{device}");
}

#[test]
fn the_assembler_is_its_buffer_and_a_state() {
    const N: usize = 6144;
    let size = core::mem::size_of::<UploadAssembler<N>>();
    assert!(size <= N + OVERHEAD, "{size}");
}

#[test]
fn fifty_megabytes_without_a_frame_end_are_one_overlong_frame() {
    let mut decoder = Decoder::<HostMessage, MAX_HOST_FRAME_LEN>::new();
    let garbage = [0x55u8; 1 << 16];
    for _ in 0..(50 << 20) / garbage.len() {
        assert!(decoder.push(&garbage).next().is_none());
    }
    let mut buf = [0u8; MAX_HOST_FRAME_LEN];
    let ping = encode(&HostMessage::Ping { nonce: 9 }, &mut buf).unwrap();
    // The garbage ends at the next 0x00.
    let mut closed = vec![0u8];
    closed.extend_from_slice(ping);
    let got: Vec<_> = decoder.push(&closed).collect();
    assert_eq!(
        got,
        [
            Err(protocol::FrameError::Overlong),
            Ok(HostMessage::Ping { nonce: 9 })
        ]
    );
    assert_eq!(decoder.stats().overlong, 1);
}

#[test]
fn endless_zeros_are_empty_frames_and_ignored() {
    let mut decoder = Decoder::<DeviceMessage, MAX_DEVICE_FRAME_LEN>::new();
    let zeros = [0u8; 1 << 16];
    for _ in 0..256 {
        assert!(decoder.push(&zeros).next().is_none());
    }
    assert_eq!(decoder.stats(), protocol::DecoderStats::default());
}

#[test]
fn an_upload_larger_than_the_buffer_is_refused_at_its_start() {
    const N: usize = 256;
    let mut assembler = UploadAssembler::<N>::new();
    assert_eq!(
        assembler.begin(N as u32 + 1, 0),
        Err(RefuseReason::BadLength)
    );
    assert_eq!(assembler.begin(u32::MAX, 0), Err(RefuseReason::BadLength));
    // Within the buffer, no chunk may go past the announced length.
    assembler.begin(10, 0).unwrap();
    assert_eq!(assembler.chunk(0, &[1; 11]), Err(RefuseReason::BadLength));
    // Endless chunks after a refusal are all refused, holding nothing.
    for offset in 0..10_000 {
        assert_eq!(
            assembler.chunk(offset, &[7; 100]),
            Err(RefuseReason::OutOfOrder)
        );
    }
    assert_eq!(assembler.commit(), Err(RefuseReason::OutOfOrder));
}
