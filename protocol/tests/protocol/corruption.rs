//! Damage on the link: flipped bits, garbage, overlong and truncated frames,
//! arbitrary bytes. A damaged frame is refused, never read as another message,
//! and the decoder is back in step at the next 0x00.

use proptest::prelude::*;
use protocol::{
    DeviceMessage, FrameError, HostMessage, MAX_DEVICE_FRAME_LEN, MAX_HOST_FRAME_LEN, decode,
};

use crate::common::{device_messages, estimate_6, frame, host_messages, largest_device_messages};

type DeviceDecoder = protocol::Decoder<DeviceMessage, MAX_DEVICE_FRAME_LEN>;
type HostDecoder = protocol::Decoder<HostMessage, MAX_HOST_FRAME_LEN>;

/// Feeds `damaged` then a 0x00 (in case the damage ate the terminator) then a
/// good frame; returns the outcomes of the damaged part and checks the good one.
fn refused_then_recovers(damaged: &[u8]) -> Vec<Result<DeviceMessage, FrameError>> {
    let mut decoder = DeviceDecoder::new();
    let mut got: Vec<_> = decoder.push(damaged).collect();
    got.extend(decoder.feed(0));
    let good = DeviceMessage::Pong { nonce: 9 };
    let after: Vec<_> = decoder.push(&frame(&good)).collect();
    assert_eq!(
        after,
        vec![Ok(good)],
        "not back in step after {damaged:02x?}"
    );
    let s = decoder.stats();
    let errors = s.cobs_errors + s.crc_errors + s.overlong + s.decode_errors;
    assert_eq!(errors as usize, got.len(), "every refusal is counted once");
    got
}

#[test]
fn every_single_bit_flip_is_caught() {
    for msg in [
        DeviceMessage::Estimate(estimate_6()),
        DeviceMessage::Pong { nonce: 1 },
    ] {
        let good = frame(&msg);
        for bit in 0..good.len() * 8 {
            let mut bad = good.clone();
            bad[bit / 8] ^= 1 << (bit % 8);
            let outcomes = refused_then_recovers(&bad);
            assert!(!outcomes.is_empty(), "bit {bit}");
            for outcome in outcomes {
                assert!(
                    matches!(outcome, Err(FrameError::Cobs | FrameError::Crc)),
                    "bit {bit}: {outcome:?}"
                );
            }
        }
    }
}

#[test]
fn every_double_bit_flip_of_a_short_frame_is_caught() {
    let good = frame(&DeviceMessage::Pong { nonce: 0x0102_0304 });
    let bits = good.len() * 8;
    for a in 0..bits {
        for b in a + 1..bits {
            let mut bad = good.clone();
            bad[a / 8] ^= 1 << (a % 8);
            bad[b / 8] ^= 1 << (b % 8);
            assert!(
                refused_then_recovers(&bad).iter().all(Result::is_err),
                "bits {a}, {b}"
            );
        }
    }
}

#[test]
fn every_truncation_is_refused() {
    let good = frame(&DeviceMessage::Estimate(estimate_6()));
    for keep in 1..good.len() - 1 {
        let got = refused_then_recovers(&good[..keep]);
        assert_eq!(got.len(), 1, "keep {keep}");
        assert!(
            matches!(got[0], Err(FrameError::Cobs | FrameError::Crc)),
            "keep {keep}: {got:?}"
        );
    }
}

#[test]
fn a_frame_missing_bytes_in_the_middle_is_refused() {
    let good = frame(&DeviceMessage::Estimate(estimate_6()));
    for gap in 0..good.len() - 1 {
        let mut bad = good.clone();
        bad.remove(gap);
        assert!(
            refused_then_recovers(&bad).iter().all(Result::is_err),
            "gap {gap}"
        );
    }
}

#[test]
fn an_overlong_frame_is_skipped_and_the_next_one_read() {
    // The device's decoder is sized for host frames; a device frame is too long for it.
    let long = frame(&largest_device_messages()[1]);
    assert!(long.len() > MAX_HOST_FRAME_LEN);
    let mut decoder = HostDecoder::new();
    let mut stream = long.to_vec();
    stream.extend_from_slice(&frame(&HostMessage::Ping { nonce: 5 }));
    let got: Vec<_> = decoder.push(&stream).collect();
    assert_eq!(
        got,
        vec![
            Err(FrameError::Overlong),
            Ok(HostMessage::Ping { nonce: 5 })
        ]
    );
    assert_eq!(decoder.stats().overlong, 1);
    assert_eq!(decoder.stats().frames_ok, 1);
}

#[test]
fn the_limit_is_exact() {
    let largest = frame(&largest_device_messages()[1]);
    assert_eq!(largest.len(), MAX_DEVICE_FRAME_LEN);
    let mut fits = DeviceDecoder::new();
    assert!(matches!(
        fits.push(&largest).collect::<Vec<_>>()[..],
        [Ok(_)]
    ));
    let mut short = protocol::Decoder::<DeviceMessage, { MAX_DEVICE_FRAME_LEN - 1 }>::new();
    assert_eq!(
        short.push(&largest).collect::<Vec<_>>(),
        vec![Err(FrameError::Overlong)]
    );
}

#[test]
fn a_zero_sized_decoder_refuses_everything_without_panicking() {
    let mut decoder = protocol::Decoder::<HostMessage, 0>::new();
    let got: Vec<_> = decoder.push(&frame(&HostMessage::Hello)).collect();
    assert_eq!(got, vec![Err(FrameError::Overlong)]);
}

#[test]
fn a_good_crc_over_a_foreign_payload_is_a_decode_error() {
    // Trailing bytes after a valid message: right CRC, wrong message.
    let mut buf = [0u8; 8];
    let mut payload = postcard::to_slice(&HostMessage::Hello, &mut buf)
        .unwrap()
        .to_vec();
    payload.push(0x55);
    let crc = crc::Crc::<u32>::new(&crc::CRC_32_ISO_HDLC).checksum(&payload);
    payload.extend_from_slice(&crc.to_le_bytes());
    let mut encoded = vec![0; payload.len() + 2];
    let n = cobs::encode(&payload, &mut encoded);
    encoded.truncate(n);
    assert_eq!(decode::<HostMessage>(&mut encoded), Err(FrameError::Decode));
}

proptest! {
    #[test]
    fn garbage_closed_by_a_zero_loses_no_frame(
        parts in prop::collection::vec(
            (0usize..64, prop::collection::vec(any::<u8>(), 0..300)),
            1..10,
        ),
    ) {
        let all = device_messages();
        let mut stream = Vec::new();
        let mut sent = Vec::new();
        for (pick, garbage) in &parts {
            stream.extend_from_slice(garbage);
            stream.push(0);
            let msg = all[pick % all.len()].clone();
            stream.extend_from_slice(&frame(&msg));
            sent.push(msg);
        }
        let mut decoder = DeviceDecoder::new();
        let got: Vec<_> = decoder.push(&stream).filter_map(Result::ok).collect();
        prop_assert_eq!(got, sent);
    }

    #[test]
    fn garbage_costs_at_most_the_frame_it_touches(
        garbage in prop::collection::vec(any::<u8>(), 1..300),
        a in 0usize..64, b in 0usize..64, c in 0usize..64,
    ) {
        let all = host_messages();
        let [a, b, c] = [a, b, c].map(|i| all[i % all.len()].clone());
        let mut stream = frame(&a).to_vec();
        stream.extend_from_slice(&garbage);
        stream.extend_from_slice(&frame(&b));
        stream.extend_from_slice(&frame(&c));
        let mut decoder = HostDecoder::new();
        let got: Vec<_> = decoder.push(&stream).filter_map(Result::ok).collect();
        // b is lost unless the garbage happened to end in 0x00.
        let lost_b = vec![a.clone(), c.clone()];
        prop_assert!(got == vec![a, b, c] || got == lost_b, "{:?}", got);
    }

    #[test]
    fn arbitrary_bytes_never_panic_and_every_outcome_is_counted(
        bytes in prop::collection::vec(any::<u8>(), 0..2000),
    ) {
        let mut decoder = DeviceDecoder::new();
        let outcomes = decoder.push(&bytes).count();
        let s = decoder.stats();
        let counted = s.frames_ok + s.cobs_errors + s.crc_errors + s.overlong + s.decode_errors;
        prop_assert_eq!(counted as usize, outcomes);
        let mut copy = bytes.clone();
        let _ = decode::<HostMessage>(&mut copy);
    }

    #[test]
    fn arbitrary_cobs_with_a_right_crc_never_panics(
        payload in prop::collection::vec(any::<u8>(), 0..200),
    ) {
        // Past the CRC, postcard gets arbitrary bytes: it must refuse them cleanly.
        let mut body = payload.clone();
        let crc = crc::Crc::<u32>::new(&crc::CRC_32_ISO_HDLC).checksum(&payload);
        body.extend_from_slice(&crc.to_le_bytes());
        let mut encoded = vec![0; body.len() + body.len() / 254 + 2];
        let n = cobs::encode(&body, &mut encoded);
        encoded.truncate(n);
        let _ = decode::<DeviceMessage>(&mut encoded.clone());
        let _ = decode::<HostMessage>(&mut encoded);
    }
}
