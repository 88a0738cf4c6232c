//! Calibration upload: host splitter and device assembler, in order and out of it.

use proptest::prelude::*;
use protocol::{
    CHUNK_MAX, HostMessage, MAX_CALIBRATION_BYTES, RefuseReason, UploadAssembler, UploadError,
    upload_messages,
};

use crate::common::frame;

const N: usize = MAX_CALIBRATION_BYTES;

fn blob(len: usize) -> Vec<u8> {
    (0..len).map(|i| (i * 7 + i / 251) as u8).collect()
}

/// What the device does with each upload message; `Ok(Some(blob))` on commit.
fn apply(dev: &mut UploadAssembler<N>, msg: &HostMessage) -> Result<Option<Vec<u8>>, RefuseReason> {
    match msg {
        HostMessage::CalibrationBegin { total_len, crc32 } => dev.begin(*total_len, *crc32)?,
        HostMessage::CalibrationChunk { offset, data } => dev.chunk(*offset, data)?,
        HostMessage::CalibrationCommit => return dev.commit().map(|b| Some(b.to_vec())),
        other => panic!("not an upload message: {other:?}"),
    }
    Ok(None)
}

fn upload(dev: &mut UploadAssembler<N>, msgs: &[HostMessage]) -> Result<Vec<u8>, RefuseReason> {
    let mut out = None;
    for m in msgs {
        out = apply(dev, m)?;
    }
    Ok(out.expect("ends with a commit"))
}

fn messages(b: &[u8]) -> Vec<HostMessage> {
    upload_messages(b).unwrap().collect()
}

#[test]
fn the_splitter_sends_begin_chunks_commit() {
    let b = blob(300);
    let msgs = messages(&b);
    assert_eq!(msgs.len(), 1 + 3 + 1);
    assert!(matches!(
        msgs[0],
        HostMessage::CalibrationBegin { total_len: 300, .. }
    ));
    let offsets: Vec<(u32, usize)> = msgs[1..4]
        .iter()
        .map(|m| match m {
            HostMessage::CalibrationChunk { offset, data } => (*offset, data.len()),
            other => panic!("{other:?}"),
        })
        .collect();
    assert_eq!(offsets, vec![(0, 128), (128, 128), (256, 44)]);
    assert_eq!(msgs[4], HostMessage::CalibrationCommit);
}

#[test]
fn the_splitter_refuses_empty_and_oversize_blobs() {
    assert!(matches!(upload_messages(&[]), Err(UploadError::Empty)));
    assert!(matches!(
        upload_messages(&blob(N + 1)),
        Err(UploadError::TooLarge)
    ));
    assert_eq!(messages(&blob(N)).len(), N / CHUNK_MAX + 2);
}

#[test]
fn a_full_size_upload_goes_through_frames() {
    let b = blob(N);
    let mut decoder = protocol::Decoder::<HostMessage, { protocol::MAX_HOST_FRAME_LEN }>::new();
    let stream: Vec<u8> = messages(&b).iter().flat_map(frame).collect();
    let received: Vec<HostMessage> = decoder.push(&stream).map(Result::unwrap).collect();
    let mut dev = Box::new(UploadAssembler::<N>::new());
    assert_eq!(upload(&mut dev, &received), Ok(b));
}

#[test]
fn out_of_order_chunks_are_refused_and_abandon_the_upload() {
    let b = blob(400);
    let msgs = messages(&b);
    let mut dev = Box::new(UploadAssembler::<N>::new());

    // Skipped chunk.
    let skipped = [&msgs[0], &msgs[2]];
    assert_eq!(apply(&mut dev, skipped[0]), Ok(None));
    assert_eq!(apply(&mut dev, skipped[1]), Err(RefuseReason::OutOfOrder));
    // The upload is gone: the next chunk in order is out of order too, and so is commit.
    assert_eq!(apply(&mut dev, &msgs[1]), Err(RefuseReason::OutOfOrder));
    assert_eq!(dev.commit(), Err(RefuseReason::OutOfOrder));

    // Repeated chunk.
    for m in &msgs[..2] {
        apply(&mut dev, m).unwrap();
    }
    assert_eq!(apply(&mut dev, &msgs[1]), Err(RefuseReason::OutOfOrder));

    // Chunk or commit with no begin.
    let mut fresh = Box::new(UploadAssembler::<N>::new());
    assert_eq!(apply(&mut fresh, &msgs[1]), Err(RefuseReason::OutOfOrder));
    assert_eq!(fresh.commit(), Err(RefuseReason::OutOfOrder));

    // After all that, a clean upload still works.
    assert_eq!(upload(&mut dev, &msgs), Ok(b));
}

#[test]
fn a_new_begin_restarts_the_upload() {
    let first = messages(&blob(500));
    let second_blob = blob(200);
    let second = messages(&second_blob);
    let mut dev = Box::new(UploadAssembler::<N>::new());
    for m in &first[..3] {
        apply(&mut dev, m).unwrap();
    }
    assert_eq!(upload(&mut dev, &second), Ok(second_blob));
}

#[test]
fn lengths_are_enforced() {
    let mut small = UploadAssembler::<64>::new();
    assert_eq!(small.begin(0, 0), Err(RefuseReason::BadLength));
    assert_eq!(small.begin(65, 0), Err(RefuseReason::BadLength));
    assert_eq!(small.begin(u32::MAX, 0), Err(RefuseReason::BadLength));
    // The protocol's limit holds even for a larger buffer.
    let mut big = Box::new(UploadAssembler::<{ N + 10 }>::new());
    assert_eq!(big.begin(N as u32 + 1, 0), Err(RefuseReason::BadLength));

    // A chunk running past total_len.
    small.begin(10, 0).unwrap();
    assert_eq!(small.chunk(0, &[1; 11]), Err(RefuseReason::BadLength));
    assert_eq!(
        small.commit(),
        Err(RefuseReason::OutOfOrder),
        "refusal abandons"
    );

    // A commit before all bytes came.
    small.begin(10, 0).unwrap();
    small.chunk(0, &[1; 6]).unwrap();
    assert_eq!(small.commit(), Err(RefuseReason::BadLength));
    assert_eq!(
        small.commit(),
        Err(RefuseReason::OutOfOrder),
        "commit ends the upload"
    );
}

#[test]
fn a_wrong_crc_is_refused() {
    let b = blob(300);
    let mut msgs = messages(&b);
    let HostMessage::CalibrationBegin { crc32, .. } = &mut msgs[0] else {
        panic!()
    };
    *crc32 ^= 1;
    let mut dev = Box::new(UploadAssembler::<N>::new());
    assert_eq!(upload(&mut dev, &msgs), Err(RefuseReason::BadCrc));

    // A flipped data bit, right CRC.
    let mut msgs = messages(&b);
    let HostMessage::CalibrationChunk { data, .. } = &mut msgs[2] else {
        panic!()
    };
    data[5] ^= 0x10;
    assert_eq!(upload(&mut dev, &msgs), Err(RefuseReason::BadCrc));
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(64))]

    #[test]
    fn any_blob_round_trips(len in 1usize..=2 * CHUNK_MAX + 3, seed in any::<u8>()) {
        let b: Vec<u8> = blob(len).iter().map(|x| x ^ seed).collect();
        let mut dev = Box::new(UploadAssembler::<N>::new());
        prop_assert_eq!(upload(&mut dev, &messages(&b)), Ok(b));
    }

    #[test]
    fn arbitrary_steps_never_panic(
        steps in prop::collection::vec(
            (0u8..3, any::<u32>(), any::<u32>(), prop::collection::vec(any::<u8>(), 0..200)),
            0..30,
        ),
    ) {
        let mut dev = UploadAssembler::<256>::new();
        for (kind, a, b, data) in steps {
            let _ = match kind {
                0 => dev.begin(a % 300, b).map(|_| 0),
                1 => dev.chunk(a % 300, &data).map(|_| 0),
                _ => dev.commit().map(<[u8]>::len),
            };
        }
    }
}
