//! `otosense plot`: a PNG of the asked size, with the curves and the alarm
//! shading in it.

use std::path::{Path, PathBuf};

use crate::{otosense, stderr};

/// Width, height and RGB pixels of a PNG.
fn decode(path: &Path) -> (u32, u32, Vec<[u8; 3]>) {
    let decoder = png::Decoder::new(std::fs::File::open(path).expect("png opens"));
    let mut reader = decoder.read_info().expect("png header");
    let mut buf = vec![0; reader.output_buffer_size()];
    let info = reader.next_frame(&mut buf).expect("png pixels");
    assert_eq!(info.color_type, png::ColorType::Rgb);
    let pixels = buf[..info.buffer_size()]
        .chunks_exact(3)
        .map(|p| [p[0], p[1], p[2]])
        .collect();
    (info.width, info.height, pixels)
}

/// Writes a trial and estimates of `rows` samples with forces on two
/// actuators, the alarm up for rows 100..150, and row 60 missing.
fn synthetic(dir: &Path, rows: usize) -> (PathBuf, PathBuf) {
    let mut trial = String::from("t_s,f1_mn,f2_mn,fx_mn\n");
    let mut est = String::from("t_s,c1,c2,f1_mn,f2_mn,fx_mn,fy_mn,tip_mm,alarm,status\n");
    for r in 0..rows {
        let t = r as f64 * 0.01;
        let (f1, f2) = (300.0 * (t * 2.0).sin().abs(), 200.0 * t);
        trial += &format!("{t:.2},{f1:.3},{f2:.3},{:.3}\n", f1 - f2);
        let alarm = u8::from((100..150).contains(&r));
        if r == 60 {
            est += &format!("{t:.2},,,,,,,,1,sensor_fault\n");
        } else {
            est += &format!(
                "{t:.2},1,1,{:.3},{:.3},{:.3},0,0.5,{alarm},ok\n",
                f1 + 5.0,
                f2 - 5.0,
                f1 - f2
            );
        }
    }
    let (trial_path, est_path) = (dir.join("trial.csv"), dir.join("est.csv"));
    std::fs::write(&trial_path, trial).expect("trial");
    std::fs::write(&est_path, est).expect("estimates");
    (est_path, trial_path)
}

fn count(pixels: &[[u8; 3]], color: [u8; 3]) -> usize {
    pixels.iter().filter(|&&p| p == color).count()
}

#[test]
fn estimate_reference_and_alarms_are_drawn_at_the_asked_size() {
    let dir = tempfile::tempdir().expect("tempdir");
    let (est, trial) = synthetic(dir.path(), 300);
    let png = dir.path().join("fig.png");
    let out = otosense()
        .arg("plot")
        .arg(&est)
        .arg("--reference")
        .arg(&trial)
        .arg("-o")
        .arg(&png)
        .args(["--size", "1200x900"])
        .output()
        .expect("plot runs");
    assert!(out.status.success(), "{}", stderr(&out));
    let (w, h, pixels) = decode(&png);
    assert_eq!((w, h), (1200, 900));
    let (blue, orange) = (
        count(&pixels, [31, 119, 180]),
        count(&pixels, [255, 150, 50]),
    );
    assert!(blue > 1000, "estimate lines (blue), {blue} pixels");
    assert!(orange > 2000, "reference lines (orange), {orange} pixels");
    // The alarm shade: red at 15 % over white.
    let shade = pixels
        .iter()
        .filter(|p| p[0] > 240 && (215..235).contains(&p[1]) && (215..235).contains(&p[2]))
        .count();
    assert!(shade > 10_000, "alarm shading, {shade} pixels");
}

#[test]
fn without_a_reference_every_quantity_gets_a_panel() {
    let dir = tempfile::tempdir().expect("tempdir");
    let (est, trial) = synthetic(dir.path(), 120);
    let size = |args: &[&Path]| {
        let png = dir.path().join("fig.png");
        let mut command = otosense();
        command.arg("plot").arg(&est);
        if let Some(r) = args.first() {
            command.arg("--reference").arg(r);
        }
        let out = command.arg("-o").arg(&png).output().expect("plot runs");
        assert!(out.status.success(), "{}", stderr(&out));
        let (w, h, _) = decode(&png);
        (w, h)
    };
    // With the reference: f1 f2 | fx; without: f1 f2 | fx fy | tip.
    let (with, without) = (size(&[trial.as_path()]), size(&[]));
    assert_eq!(with.0, 1600);
    assert_eq!(without.0, 1600);
    assert_eq!(without.1 - with.1, 300, "one more row of panels");
}

#[test]
fn a_reference_with_nothing_in_common_is_bad_input() {
    let dir = tempfile::tempdir().expect("tempdir");
    let (est, _) = synthetic(dir.path(), 10);
    let other = dir.path().join("other.csv");
    std::fs::write(&other, "t_s,v1_ul\n0,1\n").expect("write");
    let out = otosense()
        .arg("plot")
        .arg(&est)
        .arg("--reference")
        .arg(&other)
        .arg("-o")
        .arg(dir.path().join("x.png"))
        .output()
        .expect("plot runs");
    assert_eq!(out.status.code(), Some(3));
    assert!(stderr(&out).contains("no quantity in common with the reference"));
}

#[test]
fn the_sample_trial_plots() {
    let dir = tempfile::tempdir().expect("tempdir");
    let sample = PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../data/sample");
    let est = dir.path().join("rot_1.est.csv");
    let out = otosense()
        .arg("estimate")
        .arg("--calibration")
        .arg(sample.join("calibration.toml"))
        .arg("--input")
        .arg(sample.join("rot_1.csv.gz"))
        .arg("-o")
        .arg(&est)
        .output()
        .expect("estimate runs");
    assert!(out.status.success(), "{}", stderr(&out));
    let png = dir.path().join("rot_1.png");
    let out = otosense()
        .arg("plot")
        .arg(&est)
        .arg("--reference")
        .arg(sample.join("rot_1.csv.gz"))
        .arg("-o")
        .arg(&png)
        .output()
        .expect("plot runs");
    assert!(out.status.success(), "{}", stderr(&out));
    // Six forces, four x/y pairs and the tip: eight rows of two panels.
    let (w, h, _) = decode(&png);
    assert_eq!((w, h), (1600, 70 + 8 * 300));
}

#[test]
fn odd_numbers_plot_or_are_refused_in_one_line() {
    let dir = tempfile::tempdir().expect("tempdir");
    let cases = [
        ("huge", "t_s,f1_mn\n0,1.7e308\n1,-1.7e308\n2,1\n", 0),
        ("flat", "t_s,f1_mn\n0,5\n1,5\n", 0),
        ("single", "t_s,f1_mn,alarm\n3,1,1\n", 0),
        ("same time, far out", "t_s,f1_mn\n1e17,1\n1e17,2\n", 0),
        ("all empty", "t_s,f1_mn\n0,\n1,nan\n", 0),
        ("infinite time", "t_s,f1_mn\n0,1\ninf,2\n", 3),
        ("time beyond any scale", "t_s,f1_mn\n0,1\n1.7e308,2\n", 3),
    ];
    for (what, text, code) in cases {
        let (csv, png) = (dir.path().join("e.csv"), dir.path().join("e.png"));
        std::fs::write(&csv, text).expect("write");
        let out = otosense()
            .arg("plot")
            .arg(&csv)
            .arg("-o")
            .arg(&png)
            .output()
            .expect("plot runs");
        let err = stderr(&out);
        assert_eq!(out.status.code(), Some(code), "{what}: {err}");
        if code == 0 {
            assert_eq!(decode(&png).0, 1600, "{what}");
        } else {
            assert_eq!(err.lines().count(), 1, "{what}: {err}");
            assert!(
                err.contains("e.csv:3:1: t_s is not a usable time"),
                "{what}: {err}"
            );
        }
    }
}
