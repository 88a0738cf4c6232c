//! The workspace as cargo sees it: its root, its target directory (which
//! honours `CARGO_TARGET_DIR` and cargo's config, as CI expects), its
//! packages; and cargo runs inside it, so that `.cargo/config.toml` (the
//! device target's `-C target-cpu=cortex-m7`) applies to every build.

use std::{
    ffi::OsString,
    path::{Path, PathBuf},
    process::Command,
};

use anyhow::{Context, Result, bail};
use serde_json::Value;

/// The device's Rust target.
pub const DEVICE_TARGET: &str = "thumbv7em-none-eabihf";

/// The workspace this xtask belongs to.
pub struct Workspace {
    /// Its root directory.
    pub root: PathBuf,
    /// Where cargo puts what it builds.
    pub target_dir: PathBuf,
    cargo: OsString,
    packages: Vec<Value>,
}

impl Workspace {
    /// Asks cargo about the workspace around this crate.
    pub fn locate() -> Result<Self> {
        let root = Path::new(env!("CARGO_MANIFEST_DIR"))
            .parent()
            .context("xtask has no parent directory")?
            .to_path_buf();
        let cargo = std::env::var_os("CARGO").unwrap_or_else(|| "cargo".into());
        let output = Command::new(&cargo)
            .args(["metadata", "--format-version", "1", "--no-deps"])
            .current_dir(&root)
            .output()
            .context("cannot run cargo")?;
        if !output.status.success() {
            let stderr = String::from_utf8_lossy(&output.stderr);
            let first = stderr.lines().find(|l| !l.trim().is_empty()).unwrap_or("");
            bail!("cargo metadata failed: {}", first.trim());
        }
        let metadata: Value =
            serde_json::from_slice(&output.stdout).context("cargo metadata: not JSON")?;
        let target_dir = metadata["target_directory"]
            .as_str()
            .context("cargo metadata: no target_directory")?
            .into();
        let packages = metadata["packages"].as_array().cloned().unwrap_or_default();
        Ok(Self {
            root,
            target_dir,
            cargo,
            packages,
        })
    }

    /// The cargo program this xtask runs.
    pub fn cargo_program(&self) -> &OsString {
        &self.cargo
    }

    /// Runs `cargo ARGS` in the workspace root, its output going to ours.
    pub fn cargo(&self, args: &[&str]) -> Result<()> {
        self.cargo_with(args, &[])
    }

    /// Runs `cargo ARGS` with extra environment variables.
    pub fn cargo_with(&self, args: &[&str], env: &[(&str, &Path)]) -> Result<()> {
        let mut command = Command::new(&self.cargo);
        command.args(args).current_dir(&self.root);
        for (key, value) in env {
            command.env(key, value);
        }
        let status = command.status().context("cannot run cargo")?;
        if !status.success() {
            bail!("`cargo {}` failed", args.join(" "));
        }
        Ok(())
    }

    /// Whether `package` declares `feature` and a binary `bin`; `Err`
    /// says which is missing.
    pub fn has_feature_and_bin(
        &self,
        package: &str,
        feature: &str,
        bin: &str,
    ) -> Result<(), String> {
        let Some(p) = self.packages.iter().find(|p| p["name"] == package) else {
            return Err(format!("no package `{package}`"));
        };
        if p["features"].get(feature).is_none() {
            return Err(format!("package `{package}` has no feature `{feature}`"));
        }
        let is_bin = |t: &&Value| {
            t["name"] == bin
                && t["kind"]
                    .as_array()
                    .is_some_and(|k| k.iter().any(|k| k == "bin"))
        };
        if !p["targets"]
            .as_array()
            .is_some_and(|t| t.iter().any(|t| is_bin(&t)))
        {
            return Err(format!("package `{package}` has no binary `{bin}`"));
        }
        Ok(())
    }

    /// Where a release build for the device puts binary `name`.
    pub fn device_binary(&self, name: &str) -> PathBuf {
        self.target_dir
            .join(DEVICE_TARGET)
            .join("release")
            .join(name)
    }
}
