//! `otosense flash`: put firmware on the Teensy 4.0 with PJRC's
//! `teensy_loader_cli`, building it and its Intel HEX first when no file is
//! given — with a calibration and settings compiled in, so that they
//! survive every reset (the firmware's build script reads them from
//! `OTOSENSE_CALIBRATION` and `OTOSENSE_SETTINGS`). `--output` keeps the HEX
//! and loads nothing. Every way this fails (a tool missing, the build
//! failing, no board in its bootloader) ends in one line saying what to do.

use std::{
    io::{BufRead, BufReader, Read},
    path::{Path, PathBuf},
    process::{Child, Command, ExitStatus, Stdio},
    sync::mpsc,
    time::{Duration, Instant},
};

use estimator_core::Settings;

use crate::{
    cmd::upload,
    error::{Error, Result},
    screen::display::tell,
};

/// The calibration compiled in when none is given (the firmware's build
/// script's default too).
const SAMPLE_CALIBRATION: &str = "data/sample/calibration.toml";

/// What to put on the Teensy.
#[derive(Debug, Clone)]
pub enum Image {
    /// A HEX file made before.
    Hex(PathBuf),
    /// The firmware built from this workspace with `calibration` (the
    /// sample's if `None`) and `settings` compiled in.
    Build {
        /// The calibration file.
        calibration: Option<PathBuf>,
        /// The settings at boot.
        settings: Settings<f32>,
    },
}

/// The firmware build: release, for the Teensy's Cortex-M7, with the board glue.
const BUILD_ARGS: [&str; 10] = [
    "build",
    "--release",
    "-p",
    "firmware",
    "--target",
    "thumbv7em-none-eabihf",
    "--features",
    "board",
    "--bin",
    "firmware",
];
/// ELF to Intel HEX converters, in order of preference, with where they come from.
const OBJCOPY: [(&str, &str); 2] = [
    (
        "arm-none-eabi-objcopy",
        "Debian package binutils-arm-none-eabi",
    ),
    ("rust-objcopy", "cargo install cargo-binutils"),
];
const LOADER: &str = "teensy_loader_cli";
const LOADER_PACKAGE: &str = "Debian package teensy-loader-cli";

/// Runs `flash`: writes the image to `output` if given, else loads it,
/// waiting up to `wait` for a Teensy in its bootloader.
pub fn run(image: Image, output: Option<&Path>, wait: Duration) -> Result<()> {
    let (hex, id) = match image {
        Image::Hex(path) => {
            std::fs::metadata(&path).map_err(|e| Error::io(&path, e))?;
            (path, None)
        }
        Image::Build {
            calibration,
            settings,
        } => {
            let workspace = workspace()?;
            let calibration = calibration.unwrap_or_else(|| workspace.join(SAMPLE_CALIBRATION));
            // Checked here as the build script will, for a one-line error.
            let (_, id) = upload::blob(&calibration)?;
            (build(&workspace, &calibration, &settings)?, Some(id))
        }
    };
    let id = id.map_or_else(String::new, |id| format!(", calibration id {id:08x}"));
    if let Some(output) = output {
        let bytes = std::fs::copy(&hex, output).map_err(|e| Error::io(output, e))?;
        tell(&format!(
            "flash: wrote {} ({bytes} bytes of Intel HEX{id}); nothing loaded",
            output.display()
        ));
        return Ok(());
    }
    tell(&format!(
        "flash: loading {} (press the button on the Teensy if it does not start; waiting up to {} s)",
        hex.display(),
        wait.as_secs_f64()
    ));
    let hex_arg = hex.display().to_string();
    let args = ["--mcu=TEENSY40", "-w", "-v", hex_arg.as_str()];
    let (status, output) =
        run_tool(LOADER, &args, None, Some(wait)).map_err(missing(LOADER, LOADER_PACKAGE))?;
    match status {
        Some(s) if s.success() => {
            tell(&format!(
                "flash: {} is on the Teensy{id}, which is rebooting",
                hex.display()
            ));
            Ok(())
        }
        Some(s) => Err(loader_failure(s, &output)),
        None => Err(no_teensy(&format!(
            "none appeared within {} s",
            wait.as_secs_f64()
        ))),
    }
}

fn no_teensy(detail: &str) -> Error {
    Error::Device(format!(
        "no Teensy found ({detail}): connect it by USB and press the button on the board"
    ))
}

/// One line from what `teensy_loader_cli` said when it failed.
fn loader_failure(status: ExitStatus, output: &[String]) -> Error {
    let said = |what: &str| output.iter().any(|l| l.contains(what));
    if said("Unable to open device") {
        return no_teensy("teensy_loader_cli could not open one");
    }
    let last = output
        .iter()
        .rev()
        .find(|l| !l.trim().is_empty())
        .map_or("no output", |l| l.trim());
    Error::Device(format!("{LOADER} failed ({status}): {last}"))
}

/// The workspace this tool was built from, which holds the firmware.
fn workspace() -> Result<PathBuf> {
    let workspace = Path::new(env!("CARGO_MANIFEST_DIR"))
        .parent()
        .unwrap_or(Path::new("."));
    if !workspace.join("firmware").is_dir() {
        return Err(Error::Device(format!(
            "no firmware source at {}: give a HEX file to flash",
            workspace.join("firmware").display()
        )));
    }
    Ok(workspace.to_path_buf())
}

/// Builds the firmware with `calibration` and `settings` compiled in and
/// converts it to Intel HEX beside its ELF.
fn build(workspace: &Path, calibration: &Path, settings: &Settings<f32>) -> Result<PathBuf> {
    let calibration = std::path::absolute(calibration).map_err(|e| Error::io(calibration, e))?;
    let settings = toml::to_string(settings)
        .map_err(|e| Error::Device(format!("cannot write the settings for the build: {e}")))?;
    let env = [
        ("OTOSENSE_CALIBRATION", calibration.display().to_string()),
        ("OTOSENSE_SETTINGS", settings),
    ];
    tell(&format!(
        "flash: building the firmware (cargo {})",
        BUILD_ARGS.join(" ")
    ));
    let mut args: Vec<&str> = BUILD_ARGS.to_vec();
    args.push("--message-format=json-render-diagnostics");
    let (status, output) = run_tool("cargo", &args, Some((workspace, &env)), None)
        .map_err(missing("cargo", "Rust's toolchain, with rustup"))?;
    if !status.is_some_and(|s| s.success()) {
        let error = output
            .iter()
            .find(|l| l.trim_start().starts_with("error"))
            .map_or("see cargo's messages above", |l| l.trim());
        return Err(Error::Device(format!(
            "building the firmware failed: {error}"
        )));
    }
    let elf = output
        .iter()
        .filter_map(|l| serde_json::from_str::<serde_json::Value>(l).ok())
        .filter(|v| v["reason"] == "compiler-artifact" && v["target"]["name"] == "firmware")
        .find_map(|v| v["executable"].as_str().map(PathBuf::from))
        .ok_or_else(|| {
            Error::Device("building the firmware made no executable named firmware".to_string())
        })?;
    let hex = elf.with_extension("hex");
    let (elf_arg, hex_arg) = (elf.display().to_string(), hex.display().to_string());
    let args = ["-O", "ihex", elf_arg.as_str(), hex_arg.as_str()];
    for (tool, _) in OBJCOPY {
        match run_tool(tool, &args, None, None) {
            Ok((Some(s), _)) if s.success() => return Ok(hex),
            Ok((_, output)) => {
                let last = output.last().map_or("no output", |l| l.trim());
                return Err(Error::Device(format!("{tool} failed: {last}")));
            }
            Err(e) if e.kind() == std::io::ErrorKind::NotFound => {}
            Err(e) => return Err(cannot_run(tool, &e)),
        }
    }
    let [(first, package), (second, how)] = OBJCOPY;
    Err(Error::Device(format!(
        "{first} not found: install it ({package}), or {second} ({how})"
    )))
}

fn cannot_run(tool: &str, e: &std::io::Error) -> Error {
    Error::Device(format!("cannot run {tool}: {e}"))
}

/// `tool` is not installed; `source` says where it comes from.
fn missing(tool: &str, source: &str) -> impl FnOnce(std::io::Error) -> Error {
    move |e| {
        if e.kind() == std::io::ErrorKind::NotFound {
            Error::Device(format!("{tool} not found: install it ({source})"))
        } else {
            cannot_run(tool, &e)
        }
    }
}

/// Runs `tool`, echoing its output to stderr and keeping its lines (stdout
/// JSON lines are kept but not echoed). `None` status: still running after
/// `limit`, so it was stopped.
fn run_tool(
    tool: &str,
    args: &[&str],
    dir_env: Option<(&Path, &[(&str, String)])>,
    limit: Option<Duration>,
) -> std::io::Result<(Option<ExitStatus>, Vec<String>)> {
    let mut command = Command::new(tool);
    command
        .args(args)
        .stdin(Stdio::null())
        .stdout(Stdio::piped())
        .stderr(Stdio::piped());
    if let Some((dir, env)) = dir_env {
        command.current_dir(dir);
        command.envs(env.iter().map(|(k, v)| (k, v)));
    }
    let mut child = command.spawn()?;
    let (sender, lines) = mpsc::channel();
    let readers = [
        child.stdout.take().map(|s| echo(s, sender.clone())),
        child.stderr.take().map(|s| echo(s, sender)),
    ];
    let status = wait(&mut child, limit)?;
    for reader in readers.into_iter().flatten() {
        let _ = reader.join();
    }
    Ok((status, lines.into_iter().collect()))
}

/// Forwards `stream`'s lines: all to `lines`, and those that are not JSON to stderr.
fn echo(
    stream: impl Read + Send + 'static,
    lines: mpsc::Sender<String>,
) -> std::thread::JoinHandle<()> {
    std::thread::spawn(move || {
        for line in BufReader::new(stream).lines().map_while(|l| l.ok()) {
            if !line.starts_with('{') {
                tell(&format!("  {line}"));
            }
            if lines.send(line).is_err() {
                break;
            }
        }
    })
}

/// Waits for `child`, killing it after `limit`.
fn wait(child: &mut Child, limit: Option<Duration>) -> std::io::Result<Option<ExitStatus>> {
    let Some(limit) = limit else {
        return child.wait().map(Some);
    };
    let deadline = Instant::now() + limit;
    loop {
        if let Some(status) = child.try_wait()? {
            return Ok(Some(status));
        }
        if Instant::now() >= deadline {
            child.kill()?;
            child.wait()?;
            return Ok(None);
        }
        std::thread::sleep(Duration::from_millis(50));
    }
}
