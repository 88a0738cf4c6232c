//! Input that is not a file of lines (issue 11): every reader of outside
//! bytes, given `/dev/zero`, a gzip bomb or a 50 MB line, ends with the
//! contract's one-line error and exit 3, holding a few tens of MB at most.
//! Peak memory is the child's, from `wait4`: an upper bound, as it counts
//! this process's own peak from before the child started its program.

use std::{
    io::{Read, Write},
    path::{Path, PathBuf},
    process::{Command, Stdio},
    time::Instant,
};

/// Peak memory allowed for any input, KiB.
const MAX_RSS_KB: i64 = 48 * 1024;

fn sample(name: &str) -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("../data/sample")
        .join(name)
}

/// 1 GiB of a trial's header and rows as gzip, 3 MB on disk, in `dir`.
fn gzip_bomb(dir: &Path) -> PathBuf {
    // One gzip member of 16 MiB of rows, repeated: gzip readers read
    // concatenated members as one stream. Written straight to disk, so
    // that this process stays small (a child's peak counts its parent's
    // from before it started the program).
    let row = b"0.01,600,600,600,600,600,600,140,140,145,142,145,146\n";
    let member_path = dir.join("member.gz");
    let file = std::io::BufWriter::new(std::fs::File::create(&member_path).unwrap());
    let mut member = flate2::write::GzEncoder::new(file, flate2::Compression::best());
    member
        .write_all(
            b"t_s,v1_ul,v2_ul,v3_ul,v4_ul,v5_ul,v6_ul,p1_kpa,p2_kpa,p3_kpa,p4_kpa,p5_kpa,p6_kpa\n",
        )
        .unwrap();
    for _ in 0..(16 << 20) / row.len() {
        member.write_all(row).unwrap();
    }
    member.finish().unwrap().flush().unwrap();
    let bomb = dir.join("bomb.csv.gz");
    let mut out = std::fs::File::create(&bomb).unwrap();
    for _ in 0..64 {
        let mut member = std::fs::File::open(&member_path).unwrap();
        std::io::copy(&mut member, &mut out).unwrap();
    }
    bomb
}

/// A file whose first line is 50 MB long, in `dir`.
fn long_line(dir: &Path) -> PathBuf {
    let line = dir.join("line.csv");
    let mut out = std::io::BufWriter::new(std::fs::File::create(&line).unwrap());
    let chunk = vec![b'7'; 1 << 20];
    for _ in 0..50 {
        out.write_all(&chunk).unwrap();
    }
    out.write_all(b"\n1\n").unwrap();
    out.flush().unwrap();
    line
}

/// What a run of `otosense` ended with.
struct Run {
    code: Option<i32>,
    stderr: String,
    max_rss_kb: i64,
    ms: u128,
}

/// Runs `otosense args` to its end, with its peak resident memory.
// Waited for by wait4, which std's Child does not know of.
#[allow(clippy::zombie_processes)]
fn run(args: &[&str]) -> Run {
    let out = tempfile::tempdir().unwrap();
    let started = Instant::now();
    let mut child = Command::new(env!("CARGO_BIN_EXE_otosense"))
        .args(args)
        .current_dir(out.path())
        .stdin(Stdio::null())
        .stdout(Stdio::null())
        .stderr(Stdio::piped())
        .spawn()
        .expect("run otosense");
    let mut stderr = String::new();
    child
        .stderr
        .take()
        .unwrap()
        .read_to_string(&mut stderr)
        .unwrap();
    let mut status = 0;
    // SAFETY: an all-zero rusage is a valid value; wait4 fills it.
    let mut usage: nix::libc::rusage = unsafe { std::mem::zeroed() };
    // SAFETY: the pointers are to live locals; the pid is our own child,
    // not yet waited for (std's Child never waits on drop).
    let pid = unsafe { nix::libc::wait4(child.id() as i32, &mut status, 0, &mut usage) };
    assert_eq!(pid, child.id() as i32, "wait4");
    let code = nix::libc::WIFEXITED(status).then(|| nix::libc::WEXITSTATUS(status));
    Run {
        code,
        stderr,
        max_rss_kb: usage.ru_maxrss,
        ms: started.elapsed().as_millis(),
    }
}

/// `args` with `{}` replaced by `hostile` end with exit 3 and one line
/// naming `hostile` (with a line, and a column where `column`), in
/// bounded memory.
fn refused(what: &str, args: &[&str], hostile: &Path, column: bool) {
    let hostile = hostile.to_str().unwrap();
    let args: Vec<&str> = args
        .iter()
        .map(|&a| if a == "{}" { hostile } else { a })
        .collect();
    let r = run(&args);
    println!(
        "{what}: exit {:?} in {} ms, peak {} KiB: {}",
        r.code,
        r.ms,
        r.max_rss_kb,
        r.stderr.trim()
    );
    assert_eq!(r.code, Some(3), "{what}: {}", r.stderr);
    assert!(
        !r.stderr.contains("panicked") && r.stderr.lines().count() == 1,
        "{what}: {}",
        r.stderr
    );
    let place = format!("otosense: {hostile}:");
    let rest = r.stderr.strip_prefix(&place).unwrap_or_else(|| {
        panic!("{what}: names the file: {}", r.stderr);
    });
    let numbers: Vec<&str> = rest
        .split(':')
        .take_while(|p| p.parse::<u64>().is_ok())
        .collect();
    assert!(
        numbers.len() > usize::from(column),
        "{what}: line{}: {}",
        if column { " and column" } else { "" },
        r.stderr
    );
    assert!(
        r.max_rss_kb < MAX_RSS_KB,
        "{what}: {} KiB at peak",
        r.max_rss_kb
    );
}

fn cal() -> String {
    sample("calibration.toml").display().to_string()
}

fn trial() -> String {
    sample("trans_1.csv.gz").display().to_string()
}

/// Every CSV reader, `{}` standing for the file under test.
fn csv_readers() -> Vec<(&'static str, Vec<String>)> {
    let inflation = sample("inflation.csv.gz").display().to_string();
    let loading = sample("loading.csv.gz").display().to_string();
    let s = |v: &[&str]| v.iter().map(|s| s.to_string()).collect::<Vec<_>>();
    vec![
        (
            "estimate --input",
            s(&[
                "estimate",
                "--calibration",
                &cal(),
                "--input",
                "{}",
                "-o",
                "e.csv",
            ]),
        ),
        (
            "calibrate --inflation",
            s(&[
                "calibrate",
                "--inflation",
                "{}",
                "--loading",
                &loading,
                "-o",
                "c.toml",
            ]),
        ),
        (
            "calibrate --loading",
            s(&[
                "calibrate",
                "--inflation",
                &inflation,
                "--loading",
                "{}",
                "-o",
                "c.toml",
            ]),
        ),
        (
            "evaluate --estimates",
            s(&["evaluate", "--estimates", "{}", "--reference", &trial()]),
        ),
        (
            "evaluate --reference",
            s(&["evaluate", "--estimates", &trial(), "--reference", "{}"]),
        ),
        ("plot", s(&["plot", "{}", "-o", "p.png"])),
    ]
}

/// The readers of whole small files (TOML).
fn text_readers() -> Vec<(&'static str, Vec<String>)> {
    let inflation = sample("inflation.csv.gz").display().to_string();
    let loading = sample("loading.csv.gz").display().to_string();
    let s = |v: &[&str]| v.iter().map(|s| s.to_string()).collect::<Vec<_>>();
    vec![
        (
            "estimate --calibration",
            s(&[
                "estimate",
                "--calibration",
                "{}",
                "--input",
                &trial(),
                "-o",
                "e.csv",
            ]),
        ),
        (
            "calibrate --geometry",
            s(&[
                "calibrate",
                "--inflation",
                &inflation,
                "--loading",
                &loading,
                "--geometry",
                "{}",
                "-o",
                "c.toml",
            ]),
        ),
    ]
}

fn each(readers: Vec<(&'static str, Vec<String>)>, kind: &str, hostile: &Path, column: bool) {
    for (what, args) in readers {
        let args: Vec<&str> = args.iter().map(String::as_str).collect();
        refused(&format!("{what} {kind}"), &args, hostile, column);
    }
}

#[test]
fn dev_zero_is_refused_by_every_reader() {
    let zero = Path::new("/dev/zero");
    each(csv_readers(), "/dev/zero", zero, true);
    each(text_readers(), "/dev/zero", zero, true);
}

#[test]
fn a_gzip_bomb_is_refused_by_every_reader() {
    let dir = tempfile::tempdir().unwrap();
    let bomb = gzip_bomb(dir.path());
    each(csv_readers(), "gzip bomb", &bomb, false);
    each(text_readers(), "gzip bomb", &bomb, true);
}

#[test]
fn a_50_mb_line_is_refused_by_every_reader() {
    let dir = tempfile::tempdir().unwrap();
    let line = long_line(dir.path());
    each(csv_readers(), "50 MB line", &line, true);
    each(text_readers(), "50 MB line", &line, true);
}
