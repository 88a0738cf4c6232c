//! `otosense flash` without hardware: the tools it runs are scripts on a
//! PATH of the test's own, so every outcome can be staged.

use std::{
    os::unix::fs::PermissionsExt,
    path::{Path, PathBuf},
    process::Output,
};

use crate::{otosense, stderr};

/// A directory for fake tools, and a HEX file to flash.
struct Bench {
    dir: tempfile::TempDir,
}

impl Bench {
    fn new() -> Self {
        let bench = Self {
            dir: tempfile::tempdir().expect("tempdir"),
        };
        std::fs::create_dir(bench.bin()).expect("bin");
        std::fs::write(bench.hex(), ":00000001FF\n").expect("hex");
        bench
    }

    fn bin(&self) -> PathBuf {
        self.dir.path().join("bin")
    }

    fn hex(&self) -> PathBuf {
        self.dir.path().join("firmware.hex")
    }

    fn args_file(&self) -> PathBuf {
        self.dir.path().join("loader-args")
    }

    /// Installs `name` as a shell script (builtins and absolute paths only).
    fn tool(&self, name: &str, body: &str) {
        let path = self.bin().join(name);
        std::fs::write(&path, format!("#!/bin/sh\n{body}\n")).expect("script");
        std::fs::set_permissions(&path, std::fs::Permissions::from_mode(0o755)).expect("chmod");
    }

    /// A loader that records its arguments, prints `said`, and exits with `code`.
    fn loader(&self, said: &str, code: i32) {
        let record = self.args_file().display().to_string();
        self.tool(
            "teensy_loader_cli",
            &format!("echo \"$@\" > '{record}'\necho '{said}'\nexit {code}"),
        );
    }

    fn flash(&self, args: &[&str]) -> Output {
        otosense()
            .arg("flash")
            .args(args)
            .env("PATH", self.bin())
            .output()
            .expect("flash runs")
    }
}

fn one_line_error(out: &Output, code: i32) -> String {
    assert_eq!(out.status.code(), Some(code), "{}", stderr(out));
    let err = stderr(out);
    let last = err.lines().last().unwrap_or_default().to_string();
    assert!(last.starts_with("otosense: "), "{err}");
    last
}

#[test]
fn a_hex_file_goes_to_teensy_loader_cli() {
    let bench = Bench::new();
    bench.loader("Found HalfKay Bootloader", 0);
    let hex = bench.hex().display().to_string();
    let out = bench.flash(&[&hex]);
    assert!(out.status.success(), "{}", stderr(&out));
    let args = std::fs::read_to_string(bench.args_file()).expect("loader ran");
    assert_eq!(args.trim(), format!("--mcu=TEENSY40 -w -v {hex}"));
    assert!(stderr(&out).contains("is on the Teensy"));
}

#[test]
fn a_missing_loader_names_its_package() {
    let bench = Bench::new();
    let out = bench.flash(&[&bench.hex().display().to_string()]);
    let line = one_line_error(&out, 5);
    assert_eq!(
        line,
        "otosense: teensy_loader_cli not found: install it (Debian package teensy-loader-cli)"
    );
}

#[test]
fn no_board_says_to_press_its_button() {
    let bench = Bench::new();
    bench.loader("Unable to open device (hint: try -w)", 1);
    let line = one_line_error(&bench.flash(&[&bench.hex().display().to_string()]), 5);
    assert!(line.contains("no Teensy found"), "{line}");
    assert!(line.contains("press the button on the board"), "{line}");
}

#[test]
fn a_board_that_never_appears_is_given_up_on() {
    let bench = Bench::new();
    bench.tool(
        "teensy_loader_cli",
        "echo 'Waiting for Teensy device...'\nexec /bin/sleep 30",
    );
    let hex = bench.hex().display().to_string();
    let line = one_line_error(&bench.flash(&["--wait", "0.3", &hex]), 5);
    assert!(
        line.contains("no Teensy found (none appeared within 0.3 s)"),
        "{line}"
    );
}

#[test]
fn other_loader_failures_quote_it() {
    let bench = Bench::new();
    bench.loader("error writing to Teensy", 1);
    let line = one_line_error(&bench.flash(&[&bench.hex().display().to_string()]), 5);
    assert!(
        line.contains("teensy_loader_cli failed") && line.ends_with("error writing to Teensy"),
        "{line}"
    );
}

#[test]
fn a_missing_hex_file_is_an_io_error() {
    let bench = Bench::new();
    bench.loader("", 0);
    let line = one_line_error(&bench.flash(&["/nonexistent/fw.hex"]), 4);
    assert!(
        line.starts_with("otosense: /nonexistent/fw.hex: "),
        "{line}"
    );
    assert!(!bench.args_file().exists(), "the loader must not run");
}

/// A cargo that reports an ELF as the build's artifact, as `cargo build
/// --message-format=json` does, after checking it was asked the right thing.
fn fake_cargo(bench: &Bench, elf: &Path) {
    let elf = elf.display().to_string();
    let json = format!(
        r#"{{"reason":"compiler-artifact","target":{{"name":"firmware"}},"executable":"{elf}"}}"#
    );
    bench.tool(
        "cargo",
        &format!(
            "case \"$*\" in *'-p firmware --target thumbv7em-none-eabihf --features board --bin firmware'*) ;; *) echo \"error: unexpected $*\" >&2; exit 101;; esac\n\
             : > '{elf}'\necho '{json}'\necho '{{\"reason\":\"build-finished\",\"success\":true}}'"
        ),
    );
}

#[test]
fn without_a_hex_it_builds_converts_and_loads() {
    let bench = Bench::new();
    let elf = bench.dir.path().join("firmware");
    fake_cargo(&bench, &elf);
    bench.tool("arm-none-eabi-objcopy", "echo ':00000001FF' > \"$4\"");
    bench.loader("Booting", 0);
    let out = bench.flash(&[]);
    assert!(out.status.success(), "{}", stderr(&out));
    let hex = elf.with_extension("hex");
    assert!(hex.exists(), "objcopy wrote the HEX beside the ELF");
    let args = std::fs::read_to_string(bench.args_file()).expect("loader ran");
    assert_eq!(
        args.trim(),
        format!("--mcu=TEENSY40 -w -v {}", hex.display())
    );
}

#[test]
fn without_objcopy_it_names_both_ways_to_get_one() {
    let bench = Bench::new();
    fake_cargo(&bench, &bench.dir.path().join("firmware"));
    bench.loader("", 0);
    let line = one_line_error(&bench.flash(&[]), 5);
    assert_eq!(
        line,
        "otosense: arm-none-eabi-objcopy not found: install it (Debian package \
         binutils-arm-none-eabi), or rust-objcopy (cargo install cargo-binutils)"
    );
}

#[test]
fn a_failed_build_quotes_cargo() {
    let bench = Bench::new();
    bench.tool(
        "cargo",
        "echo '   Compiling firmware' >&2\necho 'error: the package firmware does not have the feature board' >&2\nexit 101",
    );
    let line = one_line_error(&bench.flash(&[]), 5);
    assert_eq!(
        line,
        "otosense: building the firmware failed: error: the package firmware does not have the feature board"
    );
}

#[test]
fn a_calibration_and_settings_are_handed_to_the_build_and_output_loads_nothing() {
    let bench = Bench::new();
    let elf = bench.dir.path().join("firmware");
    let seen = bench.dir.path().join("build-env");
    let json = format!(
        r#"{{"reason":"compiler-artifact","target":{{"name":"firmware"}},"executable":"{}"}}"#,
        elf.display()
    );
    bench.tool(
        "cargo",
        &format!(
            "echo \"$OTOSENSE_CALIBRATION\" > '{seen}'\necho \"$OTOSENSE_SETTINGS\" >> '{seen}'\n\
             : > '{elf}'\necho '{json}'",
            seen = seen.display(),
            elf = elf.display()
        ),
    );
    bench.tool("arm-none-eabi-objcopy", "echo ':00000001FF' > \"$4\"");
    bench.loader("must not run", 0);
    let calibration = Path::new(env!("CARGO_MANIFEST_DIR")).join("../data/sample/calibration.toml");
    let hex = bench.dir.path().join("fw.hex");
    let out = bench.flash(&[
        "--calibration",
        calibration.to_str().unwrap(),
        "--lever-mm",
        "20",
        "--output",
        hex.to_str().unwrap(),
    ]);
    assert!(out.status.success(), "{}", stderr(&out));
    let env = std::fs::read_to_string(&seen).expect("the build ran");
    let calibration = std::fs::canonicalize(&calibration).unwrap();
    assert!(
        env.lines()
            .next()
            .is_some_and(|l| std::fs::canonicalize(l).ok() == Some(calibration.clone())),
        "{env}"
    );
    assert!(env.contains("lever_mm = 20.0"), "{env}");
    assert!(env.contains("admissible_radius_mm = 1.45"), "{env}");
    assert_eq!(std::fs::read_to_string(&hex).unwrap(), ":00000001FF\n");
    assert!(!bench.args_file().exists(), "--output loads nothing");
    let said = stderr(&out);
    assert!(said.contains("calibration id 7c5e41bd"), "{said}");
    assert!(said.contains("nothing loaded"), "{said}");
}

#[test]
fn settings_the_device_would_refuse_are_not_built() {
    let bench = Bench::new();
    let out = bench.flash(&["--lever-mm", "-1", "--output", "/tmp/never.hex"]);
    assert_eq!(out.status.code(), Some(2), "{}", stderr(&out));
    assert!(stderr(&out).contains("lever must be"), "{}", stderr(&out));
}
