//! The estimates file (INTERFACES.md §3.4): columns and fast row formatting,
//! shared by `estimate` and the live logger.

use estimator_core::{Estimate, Status};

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
pub fn push_fixed(out: &mut Vec<u8>, x: f64, decimals: u32) {
    if !x.is_finite() {
        return;
    }
    let scale = 10u64.pow(decimals);
    let scaled = (x * scale as f64).round();
    if scaled.abs() >= 9.0e15 {
        out.extend_from_slice(format!("{x}").as_bytes());
        return;
    }
    let v = scaled as i64;
    if v < 0 {
        out.push(b'-');
    }
    let a = v.unsigned_abs();
    let mut buf = itoa::Buffer::new();
    out.extend_from_slice(buf.format(a / scale).as_bytes());
    if decimals > 0 {
        out.push(b'.');
        let frac = buf.format(a % scale).as_bytes();
        out.extend(std::iter::repeat_n(b'0', decimals as usize - frac.len()));
        out.extend_from_slice(frac);
    }
}

/// The `status` cell: `ok`, or the flags' names joined by `;`.
pub fn push_status(out: &mut Vec<u8>, status: Status) {
    if status.is_empty() {
        out.extend_from_slice(b"ok");
        return;
    }
    let mut first = true;
    for (flag, name) in Status::NAMES {
        if status.contains(flag) {
            if !first {
                out.push(b';');
            }
            out.extend_from_slice(name.as_bytes());
            first = false;
        }
    }
}

/// Appends the cells after `t_s` for one estimate of `n` actuators (each
/// preceded by a comma), in the order of [`header_columns`].
pub fn push_row(out: &mut Vec<u8>, e: &Estimate<f32>, n: usize) {
    let forces = e.forces_mn.get(..n).unwrap_or(&[]);
    for (i, f) in forces.iter().enumerate() {
        out.push(b',');
        if f.is_finite() {
            out.push(if e.contact & (1 << i) != 0 {
                b'1'
            } else {
                b'0'
            });
        }
    }
    for &f in forces {
        out.push(b',');
        push_fixed(out, f64::from(f), FORCE_DECIMALS);
    }
    let w = &e.wrench;
    let d = &e.deflection;
    let cells = [
        (w.fx_mn, FORCE_DECIMALS),
        (w.fy_mn, FORCE_DECIMALS),
        (w.tx_nmm, TORQUE_DECIMALS),
        (w.ty_nmm, TORQUE_DECIMALS),
        (d.dx_mm, LENGTH_DECIMALS),
        (d.dy_mm, LENGTH_DECIMALS),
        (d.thx_rad.to_degrees(), ANGLE_DECIMALS),
        (d.thy_rad.to_degrees(), ANGLE_DECIMALS),
        (e.tip_mm, LENGTH_DECIMALS),
    ];
    for (x, decimals) in cells {
        out.push(b',');
        push_fixed(out, f64::from(x), decimals);
    }
    out.extend_from_slice(if e.alarm { b",1," } else { b",0," });
    push_status(out, e.status);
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
        push_status(&mut v, Status::SENSOR_FAULT | Status::VOLUME_OUT_OF_RANGE);
        assert_eq!(v, b"sensor_fault;volume_out_of_range");
        v.clear();
        push_status(&mut v, Status::empty());
        assert_eq!(v, b"ok");
    }
}
