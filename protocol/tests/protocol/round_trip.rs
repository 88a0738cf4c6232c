//! Every message survives encode → decoder, however the stream is cut.

use proptest::prelude::*;
use protocol::{
    DeviceMessage, EstimateFrame, HostMessage, MAX_DEVICE_FRAME_LEN, MAX_HOST_FRAME_LEN, Message,
    decode, encode,
};

use crate::common::{device_messages, estimate_6, frame, host_messages};

type DeviceDecoder = protocol::Decoder<DeviceMessage, MAX_DEVICE_FRAME_LEN>;
type HostDecoder = protocol::Decoder<HostMessage, MAX_HOST_FRAME_LEN>;

fn round_trip<M: Message + Clone + PartialEq + core::fmt::Debug, const N: usize>(messages: &[M]) {
    let mut decoder = protocol::Decoder::<M, N>::new();
    for msg in messages {
        let bytes = frame(msg);
        let got: Vec<_> = decoder.push(&bytes).collect();
        assert_eq!(got, vec![Ok(msg.clone())]);
    }
    let stats = decoder.stats();
    assert_eq!(stats.frames_ok as usize, messages.len());
    assert_eq!(
        stats,
        protocol::DecoderStats {
            frames_ok: stats.frames_ok,
            ..Default::default()
        }
    );
}

#[test]
fn every_device_message_round_trips() {
    round_trip::<_, MAX_DEVICE_FRAME_LEN>(&device_messages());
}

#[test]
fn every_host_message_round_trips() {
    round_trip::<_, MAX_HOST_FRAME_LEN>(&host_messages());
}

#[test]
fn one_shot_decode_takes_a_frame_with_or_without_its_terminator() {
    for msg in device_messages() {
        let mut bytes = frame(&msg);
        assert_eq!(decode::<DeviceMessage>(&mut bytes.clone()), Ok(msg.clone()));
        bytes.pop();
        assert_eq!(decode::<DeviceMessage>(&mut bytes), Ok(msg));
    }
}

#[test]
fn nan_travels_as_nan() {
    let mut e = estimate_6();
    e.tip_mm = f32::NAN;
    e.wrench.fx_mn = f32::NAN;
    e.forces_mn[2] = f32::NAN;
    let mut decoder = DeviceDecoder::new();
    let got: Vec<_> = decoder
        .push(&frame(&DeviceMessage::Estimate(e.clone())))
        .collect();
    let [Ok(DeviceMessage::Estimate(back))] = got.as_slice() else {
        panic!("expected one estimate, got {got:?}");
    };
    let bits = |f: &EstimateFrame| {
        let mut v: Vec<u32> = [f.tip_mm, f.wrench.fx_mn]
            .iter()
            .map(|x| x.to_bits())
            .collect();
        v.extend(f.forces_mn.iter().map(|x| x.to_bits()));
        v
    };
    assert_eq!(bits(back), bits(&e));
}

#[test]
fn a_message_of_the_other_direction_is_a_decode_error() {
    // Host variant 7 is CalibrationCommit (no body); device variant 7 is Pong, which needs a nonce.
    let mut decoder = DeviceDecoder::new();
    let got: Vec<_> = decoder
        .push(&frame(&HostMessage::CalibrationCommit))
        .collect();
    assert_eq!(got, vec![Err(protocol::FrameError::Decode)]);
    assert_eq!(decoder.stats().decode_errors, 1);
}

#[test]
fn empty_frames_are_ignored() {
    let mut decoder = HostDecoder::new();
    let mut stream = vec![0, 0, 0];
    stream.extend_from_slice(&frame(&HostMessage::StartStream));
    stream.extend_from_slice(&[0, 0]);
    let got: Vec<_> = decoder.push(&stream).collect();
    assert_eq!(got, vec![Ok(HostMessage::StartStream)]);
    assert_eq!(decoder.stats().frames_ok, 1);
}

#[test]
fn too_small_a_buffer_is_an_error_not_a_panic() {
    let msg = DeviceMessage::Estimate(estimate_6());
    let needed = frame(&msg).len();
    let mut buf = [0u8; MAX_DEVICE_FRAME_LEN];
    for len in 0..needed {
        assert_eq!(encode(&msg, &mut buf[..len]), Err(protocol::BufferTooSmall));
    }
    assert_eq!(
        encode(&msg, &mut buf[..needed]).map(<[u8]>::len),
        Ok(needed)
    );
    assert!(protocol::encode_vec::<_, 8>(&msg).is_err());
}

proptest! {
    #[test]
    fn frames_split_anywhere_come_out_whole(
        picks in prop::collection::vec(0usize..64, 1..12),
        cuts in prop::collection::vec(1usize..40, 1..64),
    ) {
        let all = device_messages();
        let sent: Vec<_> = picks.iter().map(|&i| all[i % all.len()].clone()).collect();
        let stream: Vec<u8> = sent.iter().flat_map(frame).collect();

        let mut decoder = DeviceDecoder::new();
        let mut got = Vec::new();
        let mut rest = stream.as_slice();
        for &cut in cuts.iter().cycle() {
            if rest.is_empty() {
                break;
            }
            let (now, later) = rest.split_at(cut.min(rest.len()));
            got.extend(decoder.push(now));
            rest = later;
        }
        prop_assert_eq!(got, sent.into_iter().map(Ok).collect::<Vec<_>>());
    }

    #[test]
    fn byte_at_a_time_equals_one_push(picks in prop::collection::vec(0usize..64, 1..8)) {
        let all = host_messages();
        let stream: Vec<u8> =
            picks.iter().flat_map(|&i| frame(&all[i % all.len()])).collect();
        let mut a = HostDecoder::new();
        let mut b = HostDecoder::new();
        let one: Vec<_> = a.push(&stream).collect();
        let each: Vec<_> = stream.iter().filter_map(|&x| b.feed(x)).collect();
        prop_assert_eq!(one, each);
        prop_assert_eq!(a.stats(), b.stats());
    }
}
