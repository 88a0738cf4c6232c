//! The calibration file parser (`calfile::parse`): any text is a
//! calibration or an error with its place; a calibration it accepts writes
//! out and reads back the same.
#![no_main]

use libfuzzer_sys::fuzz_target;

fuzz_target!(|data: &[u8]| {
    let Ok(text) = std::str::from_utf8(data) else {
        return;
    };
    let Ok(estimator) = calfile::parse(text) else {
        return;
    };
    let written = calfile::to_toml(estimator.calibration()).expect("a valid calibration writes");
    let again = calfile::parse(&written).expect("a written calibration reads back");
    let rewritten = calfile::to_toml(again.calibration()).expect("writes");
    assert_eq!(written, rewritten);
});
