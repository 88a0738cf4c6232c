//! Board builds only (the `board` feature): compiles the default calibration
//! into the binary and writes its linker script. A host build of the library
//! does nothing here, so `cargo test` stays fast.
//!
//! The calibration is the TOML file at `$OTOSENSE_CALIBRATION`, or else the
//! repository's `data/sample/calibration.toml`; a relative path is taken from
//! the workspace root. It is parsed and validated with the host's own crate,
//! cast to the device's `f32`, and written postcard-encoded (what a host
//! upload carries) to `$OUT_DIR/calibration.postcard`, with its number of
//! actuators in `$OUT_DIR/calibration_actuators.rs` so that the binary can
//! refuse at compile time a calibration for another rig.
//!
//! The settings the device boots with are `$OTOSENSE_SETTINGS`, the TOML
//! of an `estimator_core::Settings` (what `otosense flash` passes), or the
//! defaults; they are checked as the device checks the host's, and written
//! as a Rust expression to `$OUT_DIR/settings.rs`, bit-exact.
//!
//! The linker script, `otosense.x`, is the bsp's `t4link.x` (same FlexRAM
//! banks and placement) with a larger stack and no heap: the device loop
//! lives in `main`'s frame (the device struct and its start-up
//! temporaries). `cargo xtask qemu` measures, by stack painting on the
//! M7: boot's `Device::new` with the device held, about 49 KB; an upload's
//! commit, about 2.3 KB (the calibration is decoded into the device's own
//! buffer); and budgets them.

fn main() -> Result<(), Box<dyn std::error::Error>> {
    println!("cargo:rerun-if-changed=build.rs");
    #[cfg(feature = "board")]
    board::run()?;
    Ok(())
}

#[cfg(feature = "board")]
mod board {
    use std::{env, error::Error, fs, path::PathBuf};

    /// Where the calibration comes from, when the variable is not set.
    const DEFAULT_CALIBRATION: &str = "data/sample/calibration.toml";
    const CALIBRATION_VAR: &str = "OTOSENSE_CALIBRATION";
    const SETTINGS_VAR: &str = "OTOSENSE_SETTINGS";

    pub fn run() -> Result<(), Box<dyn Error>> {
        let manifest = PathBuf::from(env::var("CARGO_MANIFEST_DIR")?);
        let workspace = manifest.parent().ok_or("the firmware has no workspace")?;
        let out = PathBuf::from(env::var("OUT_DIR")?);

        println!("cargo:rerun-if-env-changed={CALIBRATION_VAR}");
        let path = workspace.join(
            env::var_os(CALIBRATION_VAR).map_or_else(|| DEFAULT_CALIBRATION.into(), PathBuf::from),
        );
        println!("cargo:rerun-if-changed={}", path.display());
        let text = fs::read_to_string(&path).map_err(|e| format!("{}: {e}", path.display()))?;
        let estimator = calfile::parse(&text).map_err(|e| format!("{}: {e}", path.display()))?;
        let device = estimator.calibration().cast::<f32>();
        device
            .validate()
            .map_err(|e| format!("{}: invalid in single precision: {e}", path.display()))?;
        fs::write(
            out.join("calibration.postcard"),
            postcard::to_stdvec(&device)?,
        )?;
        fs::write(
            out.join("calibration_actuators.rs"),
            device.actuators.len().to_string(),
        )?;

        println!("cargo:rerun-if-env-changed={SETTINGS_VAR}");
        let settings: calfile::estimator_core::Settings<f32> = match env::var(SETTINGS_VAR) {
            Ok(text) => toml::from_str(&text).map_err(|e| format!("{SETTINGS_VAR}: {e}"))?,
            Err(_) => calfile::estimator_core::Settings::default(),
        };
        settings
            .validate()
            .map_err(|e| format!("{SETTINGS_VAR}: the device would refuse: {e}"))?;
        fs::write(out.join("settings.rs"), settings_expression(&settings))?;

        if env::var("CARGO_CFG_TARGET_OS")? == "none" {
            link()?;
        }
        Ok(())
    }

    /// `settings` as an expression of its exact bits.
    fn settings_expression(s: &calfile::estimator_core::Settings<f32>) -> String {
        let bits = |x: f32| format!("f32::from_bits({:#010x})", x.to_bits());
        let threshold = s
            .contact_threshold_mn
            .map_or("None".to_string(), |t| format!("Some({})", bits(t)));
        format!(
            "estimator_core::Settings {{ contact_threshold_mn: {threshold}, lever_mm: {}, \
             admissible_radius_mm: {}, clear_margin_mm: {}, alarm_z: {}, filter: {} }}",
            bits(s.lever_mm),
            bits(s.admissible_radius_mm),
            bits(s.clear_margin_mm),
            bits(s.alarm_z),
            s.filter
        )
    }

    /// Stack: boot's `Device::new` with the device it returns takes about
    /// 49 KB (`cargo xtask qemu`, `budget stack_boot`, which keeps a quarter
    /// of this free for `main`'s other locals, USB set-up and the interrupt
    /// and fault frames); the loop's deepest operation, an upload's commit,
    /// about 2.3 KB more. DTCM has 320 KB; the statics take about 14.
    const STACK_BYTES: usize = 96 * 1024;

    /// Writes `otosense.x` (on the search path) and links the binary with it.
    fn link() -> Result<(), Box<dyn Error>> {
        use imxrt_rt::{Family, FlexRamBanks, Memory, RuntimeBuilder};
        // As teensy4-bsp 0.6's build script, but for the stack and heap.
        RuntimeBuilder::from_flexspi(Family::Imxrt1060, 1984 * 1024)
            .flexram_banks(FlexRamBanks {
                ocram: 0,
                itcm: 6,
                dtcm: 10,
            })
            .heap_size(0)
            .stack(Memory::Dtcm)
            .stack_size(STACK_BYTES)
            .vectors(Memory::Dtcm)
            .text(Memory::Itcm)
            .data(Memory::Dtcm)
            .bss(Memory::Dtcm)
            .uninit(Memory::Ocram)
            .linker_script_name("otosense.x")
            .build()?;
        println!("cargo:rustc-link-arg-bins=-Totosense.x");
        Ok(())
    }
}
