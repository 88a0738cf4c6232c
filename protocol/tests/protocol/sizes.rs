//! The computed maxima are the real ones: encode each variant at its longest.

use protocol::{
    BufferTooSmall, CRC_LEN, DeviceMessage, HostMessage, MAX_DEVICE_FRAME_LEN,
    MAX_DEVICE_MESSAGE_LEN, MAX_FRAME_LEN, MAX_HOST_FRAME_LEN, MAX_HOST_MESSAGE_LEN, Message,
    encode,
};

use crate::common::{estimate_6, frame, largest_device_messages, largest_host_messages};

fn message_len<M: Message>(msg: &M) -> usize {
    let mut buf = [0u8; 256];
    postcard::to_slice(msg, &mut buf).unwrap().len()
}

fn check<M: Message + core::fmt::Debug>(largest: &[M], max_message: usize, max_frame: usize) {
    let lens: Vec<usize> = largest.iter().map(message_len).collect();
    assert_eq!(lens.iter().max(), Some(&max_message), "{lens:?}");
    let frames: Vec<usize> = largest.iter().map(|m| frame(m).len()).collect();
    assert_eq!(frames.iter().max(), Some(&max_frame), "{frames:?}");
    assert_eq!(M::MAX_FRAME_LEN, max_frame);
    // Under 254 bytes COBS adds exactly one byte, then comes the 0x00.
    assert_eq!(max_frame, max_message + CRC_LEN + 1 + 1);
    let biggest = &largest[lens.iter().position(|&l| l == max_message).unwrap()];
    let mut buf = vec![0u8; max_frame];
    assert_eq!(
        encode(biggest, &mut buf[..max_frame - 1]),
        Err(BufferTooSmall)
    );
    assert_eq!(encode(biggest, &mut buf).map(<[u8]>::len), Ok(max_frame));
}

#[test]
fn device_maximum_is_an_estimate_of_205_bytes() {
    let largest = largest_device_messages();
    assert!(matches!(largest[1], DeviceMessage::Estimate(_)));
    assert_eq!(message_len(&largest[1]), MAX_DEVICE_MESSAGE_LEN);
    assert_eq!((MAX_DEVICE_MESSAGE_LEN, MAX_DEVICE_FRAME_LEN), (199, 205));
    check(&largest, MAX_DEVICE_MESSAGE_LEN, MAX_DEVICE_FRAME_LEN);
}

#[test]
fn host_maximum_is_a_chunk_of_142_bytes() {
    let largest = largest_host_messages();
    assert!(matches!(largest[6], HostMessage::CalibrationChunk { .. }));
    assert_eq!(message_len(&largest[6]), MAX_HOST_MESSAGE_LEN);
    assert_eq!((MAX_HOST_MESSAGE_LEN, MAX_HOST_FRAME_LEN), (136, 142));
    check(&largest, MAX_HOST_MESSAGE_LEN, MAX_HOST_FRAME_LEN);
}

#[test]
fn each_variant_at_its_longest_is_as_documented() {
    let device: Vec<usize> = largest_device_messages().iter().map(message_len).collect();
    assert_eq!(device, [27, 199, 26, 109, 6, 67, 1, 6, 66, 40, 1]);
    let host: Vec<usize> = largest_host_messages().iter().map(message_len).collect();
    assert_eq!(host, [1, 6, 1, 1, 23, 11, 136, 1, 1]);
}

#[test]
fn max_frame_len_is_the_larger_direction() {
    assert_eq!(MAX_FRAME_LEN, MAX_DEVICE_FRAME_LEN.max(MAX_HOST_FRAME_LEN));
}

#[test]
fn a_six_actuator_estimate_is_between_160_and_181_bytes() {
    // Fixed part 150 bytes; the varints seq, t_us, status and frames_dropped add 4..=25.
    let mut e = estimate_6();
    let typical = frame(&DeviceMessage::Estimate(e.clone())).len();
    (e.seq, e.t_us, e.status, e.frames_dropped) = (0, 0, 0, 0);
    let least = frame(&DeviceMessage::Estimate(e.clone())).len();
    (e.seq, e.t_us, e.status, e.frames_dropped) = (u32::MAX, u64::MAX, u32::MAX, u32::MAX);
    let most = frame(&DeviceMessage::Estimate(e)).len();
    assert_eq!((least, typical, most), (160, 166, 181));
}

#[test]
fn every_settings_refusal_fits_the_wire_whole() {
    use estimator_core::SettingsError::*;
    for reason in [Threshold, Lever, Radius, ClearMargin, AlarmZ] {
        let text = reason.to_string();
        assert!(text.len() <= protocol::REFUSE_DETAIL_MAX, "{text}");
    }
}
