//! `otosense calibration upload`: check a calibration as the device will
//! use it (in `f32`), send it in chunks, and wait for the device's verdict.
//! Begin and chunks are answered only by a refusal (docs/wire-format.md),
//! so refusals are looked for between chunks and the verdict after commit.

use std::{io::Write, path::Path, time::Instant};

use protocol::{DeviceMessage, RefuseReason, UploadError, UploadMessages, upload_messages};

use crate::{
    calibration_file,
    error::{Error, Result},
    link::exchange::Exchange,
    screen::display::printable,
};

/// The calibration at `path` as the device receives it: the postcard bytes
/// of its `f32` form, and its id.
pub fn blob(path: &Path) -> Result<(Vec<u8>, u32)> {
    let single = calibration_file::read(path)?.calibration().cast::<f32>();
    single.validate().map_err(|e| {
        Error::input(
            path,
            None,
            None,
            format!("invalid calibration in single precision: {e}"),
        )
    })?;
    let blob = postcard::to_allocvec(&single)
        .map_err(|e| Error::input(path, None, None, format!("cannot encode: {e}")))?;
    Ok((blob, single.id))
}

/// Runs `calibration upload`.
pub fn run(calibration: &Path, port: Option<&str>, baud: u32) -> Result<()> {
    let started = Instant::now();
    let (blob, id) = blob(calibration)?;
    let messages = upload_messages(&blob).map_err(|e| {
        let why = match e {
            UploadError::Empty => "nothing to upload".to_string(),
            UploadError::TooLarge => format!(
                "{} bytes encoded, more than a device takes ({})",
                blob.len(),
                protocol::MAX_CALIBRATION_BYTES
            ),
        };
        Error::input(calibration, None, None, why)
    })?;
    let mut device = Exchange::open(port, baud)?;
    upload(&mut device, messages, id)?;
    // The upload is done whether or not anyone still reads stdout.
    let _ = writeln!(
        std::io::stdout(),
        "calibration {id} uploaded to {} and in use ({} bytes, {:.2} s)",
        device.path(),
        blob.len(),
        started.elapsed().as_secs_f64()
    );
    Ok(())
}

fn upload(device: &mut Exchange, messages: UploadMessages, id: u32) -> Result<()> {
    let refusal = |m: &DeviceMessage| matches!(m, DeviceMessage::CalibrationRefused { .. });
    for message in messages {
        device.send(&message)?;
        if let Some(DeviceMessage::CalibrationRefused { reason }) = device.arrived(refusal)? {
            return Err(refused(&reason));
        }
    }
    let verdict =
        device.answer(|m| matches!(m, DeviceMessage::CalibrationAck { .. }) || refusal(m))?;
    match verdict {
        Some(DeviceMessage::CalibrationAck { id: got }) if got == id => Ok(()),
        Some(DeviceMessage::CalibrationAck { id: got }) => Err(Error::Device(format!(
            "{}: the device acknowledged calibration {got}, not {id}",
            device.path()
        ))),
        Some(DeviceMessage::CalibrationRefused { reason }) => Err(refused(&reason)),
        _ => Err(device.silent("the upload")),
    }
}

/// The device's reason for refusing an upload, as one line.
pub fn refused(reason: &RefuseReason) -> Error {
    let why = match reason {
        RefuseReason::BadLength => "the bytes it got do not add up to the announced length",
        RefuseReason::BadCrc => "the CRC of the bytes it got does not match",
        RefuseReason::OutOfOrder => "a chunk came out of order",
        RefuseReason::DecodeFailed => {
            "it cannot decode the calibration (another calibration format version?)"
        }
        RefuseReason::InvalidCalibration(detail) => {
            return Error::Device(format!(
                "the device refused the calibration: invalid: {}",
                printable(detail)
            ));
        }
        RefuseReason::Busy => "it is busy; try again",
    };
    Error::Device(format!("the device refused the calibration: {why}"))
}
