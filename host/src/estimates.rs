//! The estimates file (docs/interfaces.md "Estimates"): columns and fast row formatting,
//! shared by `estimate` and the live logger.

use protocol::{Deflection, EstimateFrame, Wrench, status::status_names};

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

/// 10 to the power of each number of decimals written, exact.
const POW10: [f64; 6] = [1.0, 10.0, 100.0, 1e3, 1e4, 1e5];

/// 10^`decimals` (a table lookup on the hot path; exact either way).
fn pow10(decimals: u32) -> f64 {
    POW10
        .get(decimals as usize)
        .copied()
        .unwrap_or_else(|| 10f64.powi(decimals as i32))
}

fn rounded(x: f64, decimals: u32) -> Fixed {
    if !x.is_finite() {
        return Fixed::Empty;
    }
    let scaled = x * pow10(decimals);
    if scaled.abs() >= 9.0e15 {
        return Fixed::Plain(x);
    }
    let magnitude = (scaled.abs() + 0.5) as u64;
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

/// Appends `x` with `decimals` places; nothing (an empty cell) if not finite.
/// Rounds half away from zero through integers: one `itoa` per cell and no
/// library call for the rounding, on the hottest path of `estimate`. The
/// cell is grown to its length at once by a fixed-size copy of zeros and
/// its digits put in place, where appending its pieces cost a call each.
pub fn push_fixed(out: &mut Vec<u8>, x: f64, decimals: u32) {
    /// More zeros than any cell of a quantity's decimals (sign, 16 digits,
    /// point, 5 places) needs.
    const ZEROS: [u8; 32] = [b'0'; 32];
    let (negative, magnitude) = match rounded(x, decimals) {
        Fixed::Empty => return,
        Fixed::Plain(x) => {
            out.extend_from_slice(format!("{x}").as_bytes());
            return;
        }
        Fixed::Rounded {
            negative,
            magnitude,
        } => (negative, magnitude),
    };
    let mut buf = itoa::Buffer::new();
    let digits = buf.format(magnitude).as_bytes();
    let d = decimals as usize;
    // At least one digit before the point.
    let whole = digits.len().saturating_sub(d).max(1);
    let len = usize::from(negative) + whole + if d > 0 { d + 1 } else { 0 };
    let start = out.len();
    if len <= ZEROS.len() {
        out.extend_from_slice(&ZEROS);
        out.truncate(start + len);
    } else {
        out.resize(start + len, b'0');
    }
    lay_out(
        out.get_mut(start..).unwrap_or_default(),
        negative,
        digits,
        d,
    );
}

/// Writes a fixed-decimal cell into `cell`, of its exact length and all
/// `0`s: the sign, and `digits` with the point `d` places from the right,
/// the zeros before them left as they are.
fn lay_out(cell: &mut [u8], negative: bool, digits: &[u8], d: usize) {
    let mut from_right = digits.iter().rev();
    let mut slots = cell.iter_mut().rev();
    for slot in slots.by_ref().take(d) {
        if let Some(&digit) = from_right.next() {
            *slot = digit;
        }
    }
    if d > 0
        && let Some(point) = slots.next()
    {
        *point = b'.';
    }
    for (slot, &digit) in slots.by_ref().zip(from_right) {
        *slot = digit;
    }
    if negative && let Some(sign) = cell.first_mut() {
        *sign = b'-';
    }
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
    let mut alarm_at = 0;
    cells(frame, n, |cell| {
        out.push(b',');
        match cell {
            Cell::Contact(None) => {}
            Cell::Contact(Some(c)) => out.push(digit(c)),
            Cell::Alarm(a) => {
                alarm_at = out.len();
                out.push(digit(a));
            }
            Cell::Fixed(x, decimals) => push_fixed(out, x, decimals),
            Cell::Status(word) => push_status(out, word),
        }
    });
    alarm_at
}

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
