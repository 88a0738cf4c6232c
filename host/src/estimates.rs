//! The estimates file (INTERFACES.md §3.4): columns and fast row formatting,
//! shared by `estimate` and the live logger.

use estimator_core::Estimate;
use firmware::fault::status_names;

/// Decimals written per quantity: finer than any sensor resolves.
const FORCE_DECIMALS: u32 = 3;
const TORQUE_DECIMALS: u32 = 4;
const LENGTH_DECIMALS: u32 = 5;
const ANGLE_DECIMALS: u32 = 4;

/// The header of an estimates file for `n` actuators, without `t_s` and
/// without a line ending: `c1..cn, f1_mn..fn_mn, fx_mn, …, alarm, status`.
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
    cols
}

/// Appends `x` with `decimals` places; nothing (an empty cell) if not finite.
/// Rounds half away from zero through integers: one `itoa` per cell, and
/// no library call for the rounding, on the hottest path of `estimate`.
pub fn push_fixed(out: &mut Vec<u8>, x: f64, decimals: u32) {
    if !x.is_finite() {
        return;
    }
    let scaled = x * 10f64.powi(decimals as i32);
    if scaled.abs() >= 9.0e15 {
        out.extend_from_slice(format!("{x}").as_bytes());
        return;
    }
    let magnitude = (scaled.abs() + 0.5) as u64;
    if scaled < 0.0 && magnitude > 0 {
        out.push(b'-');
    }
    let mut buf = itoa::Buffer::new();
    let digits = buf.format(magnitude).as_bytes();
    let d = decimals as usize;
    if d == 0 {
        out.extend_from_slice(digits);
        return;
    }
    // At least one digit before the point.
    let pad = (d + 1).saturating_sub(digits.len());
    let padded = std::iter::repeat_n(b'0', pad).chain(digits.iter().copied());
    let total = pad + digits.len();
    for (i, b) in padded.enumerate() {
        if i == total - d {
            out.push(b'.');
        }
        out.push(b);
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

/// One row of an estimates file, from an offline estimate or a device frame.
#[derive(Debug, Clone, Copy)]
pub struct Row<'a> {
    /// Bit `i`: actuator `i + 1` in contact.
    pub contact: u8,
    /// Actuator forces (mN); NaN where unknown (its contact cell is then empty too).
    pub forces_mn: &'a [f32],
    /// `[fx mN, fy mN, tx N·mm, ty N·mm]`.
    pub wrench: [f32; 4],
    /// `[dx mm, dy mm, thx rad, thy rad]`.
    pub deflection: [f32; 4],
    /// Tip deflection (mm).
    pub tip_mm: f32,
    /// Alarm raised.
    pub alarm: bool,
    /// Status word: estimator flags in bits 0–15, device faults above.
    pub status: u32,
}

impl<'a> Row<'a> {
    /// The row of an estimate of `n` actuators.
    pub fn of_estimate(e: &'a Estimate<f32>, n: usize) -> Self {
        let (w, d) = (&e.wrench, &e.deflection);
        Self {
            contact: e.contact,
            forces_mn: e.forces_mn.get(..n).unwrap_or(&[]),
            wrench: [w.fx_mn, w.fy_mn, w.tx_nmm, w.ty_nmm],
            deflection: [d.dx_mm, d.dy_mm, d.thx_rad, d.thy_rad],
            tip_mm: e.tip_mm,
            alarm: e.alarm,
            status: u32::from(e.status.bits()),
        }
    }
}

/// Appends the cells after `t_s` (each preceded by a comma), in the order
/// of [`header_columns`].
pub fn push_row(out: &mut Vec<u8>, row: &Row) {
    for (i, f) in row.forces_mn.iter().enumerate() {
        out.push(b',');
        if f.is_finite() {
            out.push(if row.contact & (1 << i) != 0 {
                b'1'
            } else {
                b'0'
            });
        }
    }
    for &f in row.forces_mn {
        out.push(b',');
        push_fixed(out, f64::from(f), FORCE_DECIMALS);
    }
    let [fx, fy, tx, ty] = row.wrench;
    let [dx, dy, thx, thy] = row.deflection;
    let cells = [
        (fx, FORCE_DECIMALS),
        (fy, FORCE_DECIMALS),
        (tx, TORQUE_DECIMALS),
        (ty, TORQUE_DECIMALS),
        (dx, LENGTH_DECIMALS),
        (dy, LENGTH_DECIMALS),
        (thx.to_degrees(), ANGLE_DECIMALS),
        (thy.to_degrees(), ANGLE_DECIMALS),
        (row.tip_mm, LENGTH_DECIMALS),
    ];
    for (x, decimals) in cells {
        out.push(b',');
        push_fixed(out, f64::from(x), decimals);
    }
    out.extend_from_slice(if row.alarm { b",1," } else { b",0," });
    push_status(out, row.status);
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
    fn status_cell() {
        let mut v = Vec::new();
        push_status(&mut v, 0b11 | (1 << 20) | (1 << 30));
        assert_eq!(v, b"sensor_fault;volume_out_of_range;pump_stale;bit30");
        v.clear();
        push_status(&mut v, 0);
        assert_eq!(v, b"ok");
    }
}
