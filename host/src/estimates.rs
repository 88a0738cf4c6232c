//! The estimates file (docs/interfaces.md "Estimates"): columns and fast row formatting,
//! shared by `estimate` and the live logger.

use protocol::{Deflection, EstimateFrame, MAX_ACTUATORS, Wrench, status::status_names};

/// Decimals written per quantity: finer than any sensor resolves.
const FORCE_DECIMALS: u32 = 3;
const TORQUE_DECIMALS: u32 = 4;
const LENGTH_DECIMALS: u32 = 5;
const ANGLE_DECIMALS: u32 = 4;

/// The header of an estimates file for `n` actuators, without `t_s` and
/// without a line ending: `c1..cn, f1_mn..fn_mn, fx_mn, …, tip_mm, alarm,
/// status`, then the bound and the standard deviations (INTERFACES.md §5.1).
pub fn header_columns(n: usize) -> Vec<String> {
    let mut cols: Vec<String> = (1..=n).map(|i| format!("c{i}")).collect();
    cols.extend((1..=n).map(|i| format!("f{i}_mn")));
    cols.extend(
        [
            "fx_mn", "fy_mn", "tx_nmm", "ty_nmm", "dx_mm", "dy_mm", "thx_deg", "thy_deg", "tip_mm",
            "alarm", "status",
        ]
        .map(String::from),
    );
    cols.extend(
        [
            "tip_bound_mm",
            "fx_sd_mn",
            "fy_sd_mn",
            "tx_sd_nmm",
            "ty_sd_nmm",
            "dx_sd_mm",
            "dy_sd_mm",
            "thx_sd_deg",
            "thy_sd_deg",
        ]
        .map(String::from),
    );
    cols
}

/// How a number is written with `decimals` places.
enum Fixed {
    /// Not finite: an empty cell.
    Empty,
    /// Too large for the integer rounding: written as Rust prints it.
    Plain(f64),
    /// Rounded half away from zero: `magnitude` units of 10^-decimals.
    Rounded { negative: bool, magnitude: u64 },
}

/// Most decimals a cell is written with (more are written as this many):
/// finer than an `f32` resolves at any magnitude a cell holds, and few
/// enough that every digit after the point is in one 8-digit word.
pub const MAX_DECIMALS: u32 = 7;

/// 10 to the power of each number of decimals written, exact.
const POW10: [f64; MAX_DECIMALS as usize + 1] = [1.0, 1e1, 1e2, 1e3, 1e4, 1e5, 1e6, 1e7];

/// 10^`decimals`, as many as written.
fn pow10(decimals: u32) -> f64 {
    POW10.get(decimals as usize).copied().unwrap_or(1e7)
}

fn rounded(x: f64, decimals: u32) -> Fixed {
    if !x.is_finite() {
        return Fixed::Empty;
    }
    let scaled = x * pow10(decimals);
    if scaled.abs() >= 9.0e15 {
        return Fixed::Plain(x);
    }
    // Below 2^63: the signed conversion, cheaper, truncates alike.
    let magnitude = (scaled.abs() + 0.5) as i64 as u64;
    Fixed::Rounded {
        negative: scaled < 0.0 && magnitude > 0,
        magnitude,
    }
}

/// The number [`push_fixed`] writes for `x`, as reading the cell back
/// gives it (NaN for an empty cell): the quotient of two exact integers,
/// rounded once, is the double nearest the decimal.
pub fn fixed_value(x: f64, decimals: u32) -> f64 {
    match rounded(x, decimals) {
        Fixed::Empty => f64::NAN,
        Fixed::Plain(x) => x,
        Fixed::Rounded {
            negative,
            magnitude,
        } => {
            let v = magnitude as f64 / pow10(decimals);
            if negative { -v } else { v }
        }
    }
}

/// Appends `x` with `decimals` places (at most [`MAX_DECIMALS`]); nothing
/// (an empty cell) if not finite. Rounds half away from zero through
/// integers, on the hottest path of `estimate` (some 24 cells a row): the
/// digits are made in one word without a loop and the cell stored whole.
pub fn push_fixed(out: &mut Vec<u8>, x: f64, decimals: u32) {
    push_cell(out, false, x, decimals);
}

/// [`push_fixed`], after a comma if `comma` (stored with the cell).
/// Inlined: a call per cell cost a sixth of its writing.
#[inline(always)]
fn push_cell(out: &mut Vec<u8>, comma: bool, x: f64, decimals: u32) {
    let d = decimals.min(MAX_DECIMALS) as usize;
    match rounded(x, decimals) {
        Fixed::Rounded {
            negative,
            magnitude,
        } if magnitude < WORD => {
            let digits = eight_digits(magnitude as u32);
            let whole = significant(digits).saturating_sub(d).max(1);
            push_digits(out, comma, negative, digits, whole, d);
        }
        Fixed::Rounded {
            negative,
            magnitude,
        } => push_long(out, comma, negative, magnitude, d),
        Fixed::Empty => out.extend(comma.then_some(b',')),
        Fixed::Plain(x) => {
            out.extend(comma.then_some(b','));
            push_plain(out, x);
        }
    }
}

/// A number past the integer rounding, as Rust prints it.
#[cold]
fn push_plain(out: &mut Vec<u8>, x: f64) {
    // Writing into a Vec cannot fail.
    let _ = std::io::Write::write_fmt(out, format_args!("{x}"));
}

/// The integers whose digits fill one word.
const WORD: u64 = 100_000_000;

/// `magnitude` (from [`WORD`] to 10^16) units of 10^-`d`: more digits than
/// any `d` (at most [`MAX_DECIMALS`]), so the word of its last eight holds
/// the whole fraction and follows the digits of the words above it in full.
#[cold]
fn push_long(out: &mut Vec<u8>, comma: bool, negative: bool, magnitude: u64, d: usize) {
    let high = eight_digits((magnitude / WORD) as u32);
    push_digits(out, comma, negative, high, significant(high), 0);
    let low = eight_digits((magnitude % WORD) as u32);
    push_digits(out, false, false, low, 8 - d, d);
}

/// How many of a word's digits are significant (0 for 0): its leading
/// `0`s are the zero bytes after `^ "00000000"`, the first in the lowest.
fn significant(digits: u64) -> usize {
    8 - (digits ^ ZEROS).trailing_zeros() as usize / 8
}

/// Eight ASCII `0`s in a word.
const ZEROS: u64 = u64::from_le_bytes([b'0'; 8]);

/// Appends a comma if `comma`, the sign if `negative`, then the last
/// `whole + d` of the word's `digits` with a point before the last `d`
/// (none for `d` 0); `whole + d` is at most 8. The cell grows by a fixed
/// size, its pieces are stored at their places, each over what an earlier
/// one left past its own (the comma, the digits before the point, the
/// point, those after it, the sign), and it is cut to length.
fn push_digits(
    out: &mut Vec<u8>,
    comma: bool,
    negative: bool,
    digits: u64,
    whole: usize,
    d: usize,
) {
    /// Room for a comma, a sign, a word, the point and a word.
    const ROOM: usize = 19;
    let lead = usize::from(comma);
    let first = lead + usize::from(negative);
    // At most 10, which the compiler then knows.
    let point = (first + whole).min(10);
    // The first digit is the lowest byte: drop those before the cell's.
    let before_point = digits >> (8 * (8 - d - whole));
    // For `d` 0 the shift wraps to none, and what is stored after the point
    // is cut.
    let after_point = digits.wrapping_shr(8 * (8 - d) as u32);
    let start = out.len();
    out.extend_from_slice(&[0; ROOM]);
    let cell: Option<&mut [u8; ROOM]> = out.get_mut(start..).and_then(|c| c.try_into().ok());
    if let Some(cell) = cell {
        cell[0] = b',';
        if let Some(at) = cell.get_mut(first..first + 8) {
            at.copy_from_slice(&before_point.to_le_bytes());
        }
        cell[point] = b'.';
        if let Some(at) = cell.get_mut(point + 1..point + 9) {
            at.copy_from_slice(&after_point.to_le_bytes());
        }
        if negative && let Some(at) = cell.get_mut(lead) {
            *at = b'-';
        }
    }
    out.truncate(start + point + if d > 0 { d + 1 } else { 0 });
}

/// The 8 decimal digits of `x` (below 10^8) as ASCII, the first in the
/// lowest byte: split into halves, quarters and digits in the lanes of one
/// word, each division a multiply and shift exact over its lane's range
/// (x·5243 >> 19 is x/100 below 43,699; x·103 >> 10 is x/10 below 179).
fn eight_digits(x: u32) -> u64 {
    let halves = u64::from(x / 10_000) | (u64::from(x % 10_000) << 32);
    let hundreds = ((halves * 5243) >> 19) & 0x0000_007f_0000_007f;
    let quarters = hundreds | ((halves - hundreds * 100) << 16);
    let tens = ((quarters * 103) >> 10) & 0x000f_000f_000f_000f;
    let digits = tens | ((quarters - tens * 10) << 8);
    digits | ZEROS
}

/// The `status` cell: `ok`, or the names of the bits of a status word
/// (estimator flags, then device faults) joined by `;`.
pub fn push_status(out: &mut Vec<u8>, word: u32) {
    if word == 0 {
        out.extend_from_slice(b"ok");
        return;
    }
    for (i, name) in status_names(word).enumerate() {
        if i > 0 {
            out.push(b';');
        }
        // Writing into a Vec cannot fail.
        let _ = std::io::Write::write_fmt(out, format_args!("{name}"));
    }
}

/// One cell of an estimates row after `t_s`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Cell {
    /// An actuator's contact: empty where its force is unknown.
    Contact(Option<bool>),
    /// A number written with this many decimals.
    Fixed(f64, u32),
    /// The alarm.
    Alarm(bool),
    /// The status word.
    Status(u32),
}

/// Gives the cells after `t_s` of `frame` to `cell`, in the order of
/// [`header_columns`] for `n` actuators (cells a frame does not carry are
/// empty): the one description of a row, which the file and a program's
/// columns both follow.
pub fn cells(frame: &EstimateFrame, n: usize, mut cell: impl FnMut(Cell)) {
    let force = |i: usize| frame.forces_mn.get(i).copied().unwrap_or(f32::NAN);
    for i in 0..n {
        let known = force(i).is_finite();
        cell(Cell::Contact(
            known.then_some(frame.contact & (1 << i) != 0),
        ));
    }
    for i in 0..n {
        cell(Cell::Fixed(f64::from(force(i)), FORCE_DECIMALS));
    }
    task_cells(&frame.wrench, &frame.deflection, &mut cell);
    cell(Cell::Fixed(f64::from(frame.tip_mm), LENGTH_DECIMALS));
    cell(Cell::Alarm(frame.alarm));
    cell(Cell::Status(frame.status));
    cell(Cell::Fixed(f64::from(frame.tip_bound_mm), LENGTH_DECIMALS));
    task_cells(&frame.wrench_sd, &frame.deflection_sd, &mut cell);
}

/// Appends the cells after `t_s` of `frame` (each preceded by a comma),
/// as [`cells`] gives them. Returns where in `out` the alarm's digit is,
/// so that a latch applied later (offline `estimate`) can set it.
pub fn push_row(out: &mut Vec<u8>, frame: &EstimateFrame, n: usize) -> usize {
    // Gathered, then written in one loop: the writing of a cell is then
    // inlined once, not called from each of the row's places.
    let mut row = [Cell::Alarm(false); MAX_CELLS];
    let mut len = 0;
    cells(frame, n, |cell| {
        if let Some(slot) = row.get_mut(len) {
            *slot = cell;
            len += 1;
        }
    });
    let mut alarm_at = 0;
    for &cell in row.iter().take(len) {
        match cell {
            Cell::Fixed(x, decimals) => push_cell(out, true, x, decimals),
            Cell::Contact(c) => {
                out.push(b',');
                out.extend(c.map(digit));
            }
            Cell::Alarm(a) => {
                out.push(b',');
                alarm_at = out.len();
                out.push(digit(a));
            }
            Cell::Status(word) => {
                out.push(b',');
                push_status(out, word);
            }
        }
    }
    alarm_at
}

/// Most cells after `t_s` a row has ([`cells`]): a contact and a force per
/// actuator, and twenty more.
const MAX_CELLS: usize = 2 * MAX_ACTUATORS + 20;

fn digit(b: bool) -> u8 {
    if b { b'1' } else { b'0' }
}

/// The eight cells of a wrench and a deflection (angles in degrees).
fn task_cells(w: &Wrench, d: &Deflection, cell: &mut impl FnMut(Cell)) {
    let cells = [
        (w.fx_mn, FORCE_DECIMALS),
        (w.fy_mn, FORCE_DECIMALS),
        (w.tx_nmm, TORQUE_DECIMALS),
        (w.ty_nmm, TORQUE_DECIMALS),
        (d.dx_mm, LENGTH_DECIMALS),
        (d.dy_mm, LENGTH_DECIMALS),
        (d.thx_rad.to_degrees(), ANGLE_DECIMALS),
        (d.thy_rad.to_degrees(), ANGLE_DECIMALS),
    ];
    for (x, decimals) in cells {
        cell(Cell::Fixed(f64::from(x), decimals));
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn fixed(x: f64, d: u32) -> String {
        let mut v = Vec::new();
        push_fixed(&mut v, x, d);
        String::from_utf8(v).unwrap()
    }

    #[test]
    fn fixed_decimals() {
        assert_eq!(fixed(1.5, 3), "1.500");
        assert_eq!(fixed(-0.0004, 3), "0.000");
        assert_eq!(fixed(-0.0006, 3), "-0.001");
        assert_eq!(fixed(-12.34567, 4), "-12.3457");
        assert_eq!(fixed(0.00001, 5), "0.00001");
        assert_eq!(fixed(7.0, 0), "7");
        assert_eq!(fixed(f64::NAN, 3), "");
        assert_eq!(fixed(f64::INFINITY, 3), "");
        assert_eq!(fixed(1e300, 3).parse::<f64>().unwrap(), 1e300);
    }

    #[test]
    fn a_fixed_value_is_what_reading_its_cell_gives() {
        let mut x = -3.0f64;
        while x < 3.0 {
            for d in [0, 3, 4, 5] {
                let text = fixed(x, d);
                let read = text.parse::<f64>().unwrap();
                assert_eq!(fixed_value(x, d), read, "{x} to {d} places: '{text}'");
            }
            x += 0.000_123_7;
        }
        assert!(fixed_value(f64::NAN, 3).is_nan());
        assert_eq!(fixed_value(1e300, 3), 1e300);
    }

    #[test]
    fn a_fixed_cell_is_its_value_printed_to_its_places() {
        // Magnitudes from 1e-7 to 1e9, both signs, every digit count (larger
        // ones, past the integer rounding, are written as Rust prints them).
        let mut x = 1e-7f64;
        while x < 1e9 {
            for signed in [x, -x] {
                for d in 0..=6 {
                    let expected = format!("{:.*}", d as usize, fixed_value(signed, d));
                    assert_eq!(fixed(signed, d), expected, "{signed} to {d} places");
                }
            }
            x *= 1.37;
        }
    }

    /// Checks `x`'s cell to `d` places against Rust's own printing of the
    /// cell's value (exact while the integer is below 2^52: the double
    /// nearest the decimal is then within far less than half a place of
    /// it), alone and after a comma.
    fn check_printed(x: f64, d: u32, cell: &mut Vec<u8>) {
        cell.clear();
        push_fixed(cell, x, d);
        let value = fixed_value(x, d);
        if value.is_finite() && (value * 10f64.powi(d as i32)).abs() < (1u64 << 52) as f64 {
            let printed = format!("{:.*}", d as usize, value);
            assert_eq!(
                String::from_utf8_lossy(cell),
                printed,
                "{x:e} to {d} places"
            );
        }
        let alone = cell.clone();
        cell.clear();
        push_cell(cell, true, x, d);
        assert_eq!(cell.first(), Some(&b','));
        assert_eq!(cell.get(1..), Some(&alone[..]), "{x:e} after a comma");
    }

    #[test]
    fn every_kind_of_f32_is_written_as_printed() {
        let mut cell = Vec::new();
        let mut state = 0x9e37_79b9_7f4a_7c15u64;
        for _ in 0..500_000 {
            state ^= state << 13;
            state ^= state >> 7;
            state ^= state << 17;
            let x = f64::from(f32::from_bits(state as u32));
            check_printed(x, (state >> 32) as u32 % 8, &mut cell);
        }
        // A few f32 ulps either side of each rounding tie of small integers.
        for d in [0u32, 3, 4, 5, 6] {
            for k in (0..3_000_000u64).step_by(41) {
                let tie = (k as f64 + 0.5) / 10f64.powi(d as i32);
                let mut below = tie as f32;
                let mut above = below;
                for _ in 0..3 {
                    for x in [below, above] {
                        check_printed(f64::from(x), d, &mut cell);
                        check_printed(-f64::from(x), d, &mut cell);
                    }
                    below = below.next_down();
                    above = above.next_up();
                }
            }
        }
        // Past one word of digits, and past the integer rounding.
        for x in [123_456_789.0, 4.5e15, 8.999e15, 9e15, 1e300] {
            for d in 0..=7 {
                check_printed(x / 10f64.powi(d as i32), d, &mut cell);
                check_printed(-x / 10f64.powi(d as i32), d, &mut cell);
            }
        }
    }

    #[test]
    fn eight_digits_in_every_lane() {
        // The lanes are independent: every 4-digit value in both halves.
        for k in 0..10_000u32 {
            for x in [k * 10_001, k * 10_000 + 9_999 - k] {
                let digits = eight_digits(x).to_le_bytes();
                assert_eq!(digits, *format!("{x:08}").as_bytes(), "{x}");
            }
        }
    }

    #[test]
    fn status_cell() {
        let mut v = Vec::new();
        push_status(&mut v, 0b11 | (1 << 20) | (1 << 30));
        assert_eq!(v, b"sensor_fault;volume_out_of_range;pump_stale;bit30");
        v.clear();
        push_status(&mut v, 0);
        assert_eq!(v, b"ok");
    }
}
