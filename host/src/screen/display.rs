//! How values and device text reach the user: on the dashboard, in status
//! lines, and on stderr.

use std::io::Write;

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

/// Device text made safe to print: control characters (a terminal would
/// obey escape sequences) become `�`.
pub fn printable(text: &str) -> String {
    text.chars()
        .map(|c| if c.is_control() { '\u{fffd}' } else { c })
        .collect()
}

/// A line on stderr. A closed stderr (`2>&1 | head`) must not end a command
/// half-way, as `eprintln!` would by panicking.
pub fn tell(line: &str) {
    let _ = writeln!(std::io::stderr(), "{line}");
}
