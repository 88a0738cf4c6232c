//! How values read on screen (dashboard and status line alike).

use crate::estimates::push_status;

/// `x` with `decimals` places, or a dash where it could not be computed.
pub fn num(x: f32, decimals: usize) -> String {
    if x.is_finite() {
        format!("{x:.decimals$}")
    } else {
        "—".to_string()
    }
}

/// A status word as the `status` cell of the log writes it: `ok`, or the
/// names of its bits.
pub fn status_text(word: u32) -> String {
    let mut cell = Vec::new();
    push_status(&mut cell, word);
    String::from_utf8_lossy(&cell).into_owned()
}
