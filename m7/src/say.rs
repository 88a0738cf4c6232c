//! Lines to the host's standard output over semihosting, each formatted
//! into a buffer first so that it leaves in one call.

use core::fmt::Write;

use cortex_m_semihosting::hio;

/// Longest line; longer ones are cut.
const LINE_MAX: usize = 1024;

/// Prints one line.
pub fn line(args: core::fmt::Arguments) {
    let mut text: heapless::String<LINE_MAX> = heapless::String::new();
    // A line too long for the buffer is cut, not lost.
    let _ = text.write_fmt(args);
    if let Ok(mut out) = hio::hstdout() {
        let _ = out.write_all(text.as_bytes());
        let _ = out.write_all(b"\n");
    }
}

/// `println!` over semihosting.
macro_rules! say {
    ($($arg:tt)*) => {
        $crate::say::line(format_args!($($arg)*))
    };
}
pub(crate) use say;
