//! The free-inflation characterisation rehearsed with the tool itself
//! (issue 8, item 4): the virtual rig sweeps the robot out of the canal, the
//! monitor's own logger records the frames, and `calibrate` fits from that
//! recording a calibration as good as the one from the long file.

use std::path::Path;

use estimator_core::Calibration;
use otosense::{
    cmd::{calibrate, estimate::Zero, evaluate::Evaluation},
    record::csv_log::CsvLog,
    table::Table,
};
use protocol::{Decoder, DeviceMessage, HostMessage, MAX_DEVICE_FRAME_LEN};
use system_tests::{estimate_and_evaluate, sample};
use virtual_rig::{MemoryPort, Rig, Script, Sweep, plant::SWEEPS};

/// The device's conversions take 5 ms; polling every 0.5 ms keeps its pace
/// and keeps a 150 s in-turn run short in a debug build.
const STEP_US: u64 = 500;
/// The link is drained once a simulated second.
const CHUNK_US: u64 = 1_000_000;
/// Trials of each kind: contact, translation, rotation.
const TRIALS: [&str; 3] = ["contact_d1.0", "trans_1", "rot_1"];
/// Sensor 3 is unplugged for this second of every run (its chunk index):
/// its readings are missing there, and only those samples may go.
const UNPLUGGED_S: usize = 10;

fn sample_calibration() -> Calibration<f64> {
    calfile::parse(&std::fs::read_to_string(sample("calibration.toml")).unwrap())
        .unwrap()
        .calibration()
        .clone()
}

/// Runs the rig's free-inflation sweeps and writes what it streams with the
/// monitor's logger into `path`; returns the number of frames.
fn record(sweep: Sweep, path: &Path) -> usize {
    let cal = sample_calibration();
    let script = Script {
        free_inflation: Some(sweep),
        ..Script::default()
    };
    let duration_us = ((script.free_inflation_s(6).unwrap() + 0.5) * 1e6) as u64;
    let mut rig: Rig<6> = Rig::new(cal.clone(), &cal, script, |_| {}).unwrap();
    let (host, mut device_end) = MemoryPort::pair(1 << 20);
    let mut buf = [0u8; protocol::MAX_HOST_FRAME_LEN];
    host.send(protocol::encode(&HostMessage::StartStream, &mut buf).unwrap());
    let mut decoder = Decoder::<DeviceMessage, MAX_DEVICE_FRAME_LEN>::new();
    let mut log = CsvLog::create(path).unwrap();
    let (mut frames, mut seq) = (0, None);
    for second in 0..duration_us.div_ceil(CHUNK_US) as usize {
        rig.injector()
            .sensor(2, |f| f.absent = second == UNPLUGGED_S);
        rig.run(CHUNK_US, STEP_US, &mut device_end);
        for message in decoder.push(&host.take()) {
            if let DeviceMessage::Estimate(frame) = message.expect("clean link") {
                // Every frame reaches the log: none lost on the way.
                assert_eq!(frame.seq, seq.map_or(0, |s: u32| s + 1));
                seq = Some(frame.seq);
                log.write(&frame).unwrap();
                frames += 1;
            }
        }
    }
    log.flush().unwrap();
    frames
}

/// The mean over actuators of the actuator-force MAE (mN).
fn force_mae(e: &Evaluation) -> f64 {
    (1..=6)
        .map(|i| e.quantities[&format!("f{i}_mn")].mae)
        .sum::<f64>()
        / 6.0
}

/// Calibrates from `inflation` with the sample's loading file; per trial
/// of [`TRIALS`], the force MAE with that calibration.
fn errors(dir: &Path, inflation: &Path, name: &str) -> Vec<f64> {
    let cal = dir.join(format!("{name}.toml"));
    let (_, reports) = calibrate::run(inflation, &sample("loading.csv.gz"), None, &cal).unwrap();
    let found: Vec<usize> = reports.iter().map(|r| r.sweeps).collect();
    println!("{name}: sweeps found per actuator {found:?}");
    // The long file sweeps each actuator twice, the rig three times: the
    // fit must find every one of them, unbroken by the rest or the faults.
    let expected = if name == "long" { 2 } else { SWEEPS };
    assert!(found.iter().all(|&k| k == expected), "{found:?}");
    TRIALS
        .iter()
        .map(|trial| force_mae(&estimate_and_evaluate(dir, &cal, trial, None, Zero::Auto)))
        .collect()
}

fn as_good_as_the_long_file(sweep: Sweep, name: &str) {
    let dir = tempfile::tempdir().unwrap();
    let recording = dir.path().join(format!("{name}.csv"));
    let frames = record(sweep, &recording);
    let table = Table::read(&recording).unwrap();
    let column = |c: &str| table.header.find(c).unwrap();
    let (p3, status) = (column("p3_kpa"), column("status"));
    let missing = (0..table.len())
        .filter(|&r| table.cell(r, p3).unwrap().is_none())
        .count();
    let out_of_range = (0..table.len())
        .filter(|&r| {
            let status = String::from_utf8_lossy(table.text(r, status)).to_string();
            status.split(';').any(|s| s == "volume_out_of_range")
        })
        .count();
    println!(
        "{name}: {frames} frames, {missing} without sensor 3, {out_of_range} volume_out_of_range"
    );
    // The unplugged second shows as missing readings. The sweeps leave the
    // loading range, which the device flags (on every row in turn, where
    // some actuator is always at rest): those rows must count.
    assert!((150..=250).contains(&missing), "{missing}");
    assert!(out_of_range > frames / 3, "{out_of_range} of {frames}");
    let long = errors(dir.path(), &sample("inflation.csv.gz"), "long");
    let recorded = errors(dir.path(), &recording, name);
    println!("{:<14} {:>10} {:>10} {:>8}", "trial", "long", name, "ratio");
    for ((trial, l), r) in TRIALS.iter().zip(&long).zip(&recorded) {
        println!("{trial:<14} {l:>10.3} {r:>10.3} {:>8.3}", r / l);
    }
    let (l, r) = (
        long.iter().sum::<f64>() / long.len() as f64,
        recorded.iter().sum::<f64>() / recorded.len() as f64,
    );
    println!("{:<14} {l:>10.3} {r:>10.3} {:>8.3}", "mean", r / l);
    for ((trial, l), r) in TRIALS.iter().zip(&long).zip(&recorded) {
        assert!(
            *r <= 1.15 * l,
            "{trial}: force MAE {r:.3} mN from the {name} recording, {l:.3} mN from the long file"
        );
    }
}

#[test]
fn a_recording_of_sweeps_together_calibrates_as_well_as_the_long_file() {
    as_good_as_the_long_file(Sweep::Together, "together");
}

#[test]
fn a_recording_of_sweeps_in_turn_calibrates_as_well_as_the_long_file() {
    as_good_as_the_long_file(Sweep::InTurn, "in-turn");
}

/// The sample's long file, per actuator: its rows' `(t_s, volume, pressure)`
/// as written.
fn long_file() -> Vec<Vec<(String, String, String)>> {
    let table = Table::read(&sample("inflation.csv.gz")).unwrap();
    let column = |name: &str| table.header.find(name).unwrap();
    let [t, actuator, v, p] = ["t_s", "actuator", "volume_ul", "pressure_kpa"].map(column);
    let mut groups = vec![Vec::new(); 6];
    for r in 0..table.len() {
        let cell = |i: usize| String::from_utf8_lossy(table.text(r, i)).to_string();
        let i: usize = cell(actuator).parse().unwrap();
        groups[i - 1].push((cell(t), cell(v), cell(p)));
    }
    groups
}

/// Writes rows of `(t_s, volumes, pressures)` as the monitor's log lays
/// them out (its estimate columns reduced to `status`, which says what the
/// device says of a free-inflation row).
fn write_recording(path: &Path, rows: impl Iterator<Item = (String, Vec<String>, Vec<String>)>) {
    let mut text = String::from("seq,t_s");
    text += &(1..=6).map(|i| format!(",v{i}_ul")).collect::<String>();
    text += &(1..=6).map(|i| format!(",p{i}_kpa")).collect::<String>();
    text += ",status\n";
    for (seq, (t, v, p)) in rows.enumerate() {
        text += &format!(
            "{seq},{t},{},{},volume_out_of_range\n",
            v.join(","),
            p.join(",")
        );
    }
    std::fs::write(path, text).unwrap();
}

fn calibration(dir: &Path, inflation: &Path, name: &str) -> Calibration<f64> {
    let out = dir.join(format!("{name}.toml"));
    calibrate::run(inflation, &sample("loading.csv.gz"), None, &out)
        .unwrap()
        .0
}

#[test]
fn the_long_file_as_a_recording_of_sweeps_together_gives_the_same_calibration() {
    // Row k holds every actuator's k-th sample: each actuator's samples, in
    // order, are the long file's.
    let dir = tempfile::tempdir().unwrap();
    let groups = long_file();
    let recording = dir.path().join("together.csv");
    write_recording(
        &recording,
        (0..groups[0].len()).map(|k| {
            let at = |f: fn(&(String, String, String)) -> String| {
                groups.iter().map(|g| f(&g[k])).collect::<Vec<_>>()
            };
            (
                groups[0][k].0.clone(),
                at(|s| s.1.clone()),
                at(|s| s.2.clone()),
            )
        }),
    );
    let long = calibration(dir.path(), &sample("inflation.csv.gz"), "long");
    let recorded = calibration(dir.path(), &recording, "together");
    assert_eq!(recorded, long);
}

#[test]
fn rest_while_the_others_are_swept_keeps_the_long_files_noise_floor() {
    // The long file's sweeps one actuator after another, the others at
    // rest meanwhile (reading their own rest pressures): 5/6 of each
    // actuator's rows are at zero volume. Its sweeps keep their hysteresis,
    // which is what the noise floor is made of.
    let dir = tempfile::tempdir().unwrap();
    let groups = long_file();
    let rest: Vec<Vec<String>> = groups
        .iter()
        .map(|g| {
            g.iter()
                .filter(|s| s.1.parse::<f64>().unwrap() == 0.0)
                .map(|s| s.2.clone())
                .collect()
        })
        .collect();
    let recording = dir.path().join("in-turn.csv");
    let rows = groups.iter().enumerate().flat_map(|(i, g)| {
        let rest = &rest;
        g.iter().enumerate().map(move |(k, (t, v, p))| {
            let mut volumes = vec!["0".to_string(); 6];
            let mut pressures: Vec<String> = rest.iter().map(|r| r[k % r.len()].clone()).collect();
            volumes[i] = v.clone();
            pressures[i] = p.clone();
            (t.clone(), volumes, pressures)
        })
    });
    write_recording(&recording, rows);
    let long = calibration(dir.path(), &sample("inflation.csv.gz"), "long");
    let recorded = calibration(dir.path(), &recording, "in-turn");
    for (i, (l, r)) in long.actuators.iter().zip(&recorded.actuators).enumerate() {
        let (l, r) = (l.noise_floor_mn, r.noise_floor_mn);
        println!(
            "actuator {}: noise floor {l:.1} mN long, {r:.1} mN in turn",
            i + 1
        );
        // Kept whole, the rest takes it 13–16 % lower.
        assert!((r / l - 1.0).abs() < 0.05, "actuator {}: {r} vs {l}", i + 1);
    }
    let cal = |name: &str| dir.path().join(format!("{name}.toml"));
    for trial in TRIALS {
        let [l, r] = ["long", "in-turn"].map(|c| {
            force_mae(&estimate_and_evaluate(
                dir.path(),
                &cal(c),
                trial,
                None,
                Zero::Auto,
            ))
        });
        println!("{trial}: force MAE {l:.3} mN long, {r:.3} mN in turn");
        assert!(r <= 1.15 * l, "{trial}: {r} vs {l}");
    }
}
