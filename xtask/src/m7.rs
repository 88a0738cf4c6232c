//! The Cortex-M7 test binary (`m7/`): built with the firmware's flags, run
//! under QEMU, and its report read back from its output lines.

use std::{collections::BTreeMap, path::PathBuf, time::Duration};

use anyhow::{Context, Result, bail};

use crate::{
    elf, emulator,
    workspace::{DEVICE_TARGET, Workspace},
};

/// QEMU's run takes about a second; this only catches a hang.
const TIMEOUT: Duration = Duration::from_secs(60);

/// Which build of m7.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Variant {
    /// The production core.
    Core,
    /// The deliberate regression (an SVD pseudo-inverse in the step) that
    /// the step budget must catch.
    RegressionPinv,
}

impl Variant {
    fn features(self) -> &'static str {
        match self {
            Variant::Core => "qemu",
            Variant::RegressionPinv => "regression-pinv",
        }
    }
}

/// Builds m7 for the device, as the firmware is built (release profile,
/// the workspace's `.cargo/config.toml`), checks that it was compiled for the
/// Cortex-M7's double-precision FPU, and returns its path.
pub fn build(ws: &Workspace, variant: Variant) -> Result<PathBuf> {
    let args = ["build", "-p", "m7", "--release", "--target", DEVICE_TARGET];
    ws.cargo(&[&args[..], &["--features", variant.features()]].concat())?;
    let path = ws.device_binary("m7");
    let data = std::fs::read(&path).with_context(|| format!("cannot read {}", path.display()))?;
    elf::cpu(&data)
        .and_then(|cpu| cpu.require_cortex_m7())
        .with_context(|| path.display().to_string())?;
    Ok(path)
}

/// Builds and runs m7; its report, and whether QEMU exited with success.
pub fn run(ws: &Workspace, variant: Variant) -> Result<(Report, bool)> {
    let elf = build(ws, variant)?;
    let run = emulator::run(&elf, TIMEOUT)?;
    let report = Report::parse(&run.stdout)?;
    Ok((report, run.status.success()))
}

/// One compared quantity: `vectors NAME COUNT host MAX TOL ref MAX TOL`.
#[derive(Debug, Clone, PartialEq)]
pub struct Quantity {
    /// Its name.
    pub name: String,
    /// Vectors compared.
    pub count: u64,
    /// Largest |M7 f32 − host f32|.
    pub host_max: f64,
    /// Its tolerance.
    pub host_tolerance: f64,
    /// Largest |M7 f32 − f64 reference|.
    pub reference_max: f64,
    /// Its tolerance.
    pub reference_tolerance: f64,
}

impl Quantity {
    /// Both differences within tolerance.
    pub fn within(&self) -> bool {
        self.host_max <= self.host_tolerance && self.reference_max <= self.reference_tolerance
    }
}

/// Cases checked and how many failed: `vectors NAME COUNT mismatches N`.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct Checked {
    /// Cases.
    pub count: u64,
    /// Failed cases.
    pub mismatches: u64,
}

/// What m7 printed, line by line.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct Report {
    /// The step's quantities.
    pub quantities: Vec<Quantity>,
    /// Calibration validations.
    pub validation: Checked,
    /// Encoded frames.
    pub frames: Checked,
    /// The typical reading's label.
    pub typical: String,
    /// The costliest reading's label.
    pub worst: String,
    /// Instructions per operation (`count NAME N`).
    pub counts: BTreeMap<String, u64>,
    /// The method's own check: measured and true instruction count.
    pub method_check: Option<(u64, u64)>,
    /// Stack bytes per operation (`stack NAME N`), in order.
    pub stack: Vec<(String, u64)>,
    /// Mismatch lines, as printed.
    pub mismatches: Vec<String>,
    /// Error lines, as printed.
    pub errors: Vec<String>,
    /// Lines this parser does not know.
    pub other: Vec<String>,
    /// Failures m7 counted (`done N`); `None` if it never finished.
    pub failures: Option<u64>,
}

impl Report {
    /// Reads m7's output.
    pub fn parse(text: &str) -> Result<Self> {
        let mut r = Report::default();
        for line in text.lines().map(str::trim).filter(|l| !l.is_empty()) {
            let words: Vec<&str> = line.split_whitespace().collect();
            let number = |i: usize| -> Result<u64> {
                let w = words
                    .get(i)
                    .with_context(|| format!("short line from m7: {line}"))?;
                w.parse()
                    .with_context(|| format!("not a count in m7's line: {line}"))
            };
            let real = |i: usize| -> Result<f64> {
                let w = words
                    .get(i)
                    .with_context(|| format!("short line from m7: {line}"))?;
                w.parse()
                    .with_context(|| format!("not a number in m7's line: {line}"))
            };
            let rest = |i: usize| words.get(i..).map(|w| w.join(" ")).unwrap_or_default();
            match words.as_slice() {
                [
                    "vectors",
                    kind @ ("validation" | "frames"),
                    _,
                    "mismatches",
                    _,
                ] => {
                    let checked = Checked {
                        count: number(2)?,
                        mismatches: number(4)?,
                    };
                    match *kind {
                        "validation" => r.validation = checked,
                        _ => r.frames = checked,
                    }
                }
                ["vectors", name, _, "host", _, _, "ref", _, _] => r.quantities.push(Quantity {
                    name: name.to_string(),
                    count: number(2)?,
                    host_max: real(4)?,
                    host_tolerance: real(5)?,
                    reference_max: real(7)?,
                    reference_tolerance: real(8)?,
                }),
                ["typical", ..] => r.typical = rest(1),
                ["count", "method_check", _, _] => r.method_check = Some((number(2)?, number(3)?)),
                ["count", "step_worst", _, ..] => {
                    r.counts.insert("step_worst".into(), number(2)?);
                    r.worst = rest(3);
                }
                ["count", name, _] => {
                    r.counts.insert(name.to_string(), number(2)?);
                }
                ["stack", name, _] => r.stack.push((name.to_string(), number(2)?)),
                ["mismatch", ..] => r.mismatches.push(line.to_string()),
                ["error", ..] => r.errors.push(line.to_string()),
                ["done", _] => r.failures = Some(number(1)?),
                _ => r.other.push(line.to_string()),
            }
        }
        Ok(r)
    }

    /// Instructions of operation `name`.
    pub fn count(&self, name: &str) -> Result<u64> {
        match self.counts.get(name) {
            Some(&n) => Ok(n),
            None => bail!("m7 reported no instruction count for {name}"),
        }
    }

    /// Stack bytes of operation `name`.
    pub fn stack_of(&self, name: &str) -> Result<u64> {
        match self.stack.iter().find(|(n, _)| n == name) {
            Some(&(_, n)) => Ok(n),
            None => bail!("m7 reported no stack figure for {name}"),
        }
    }

    /// Every check held: m7 finished with no failure, every vector within
    /// tolerance, and the counting method measured its own check exactly.
    pub fn passed(&self) -> bool {
        self.errors.is_empty()
            && self.mismatches.is_empty()
            && self.failures == Some(0)
            && !self.quantities.is_empty()
            && self.quantities.iter().all(Quantity::within)
            && self.validation.count > 0
            && self.validation.mismatches == 0
            && self.frames.count > 0
            && self.frames.mismatches == 0
            && self.method_check.is_some_and(|(got, want)| got == want)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    const GOOD: &str = "\
vectors validation 14 mismatches 0
typical trans_1 row 1002
vectors forces_mn 385 host 0e0 0 ref 1.3375935475323786e-4 5e-2
vectors tip_mm 385 host 0e0 0 ref 2.0468863439759843e-6 5e-4
vectors contact/alarm/status 385 host 0 0 ref 0 0
vectors frames 385 mismatches 0
count method_check 38 38
count step_typical 3262
count step_worst 3270 soft: K near singular
count validate 98471
stack step 472
stack encode 216
done 0
";

    #[test]
    fn reads_a_passing_report() {
        let r = Report::parse(GOOD).unwrap();
        assert!(r.passed());
        assert_eq!(
            r.validation,
            Checked {
                count: 14,
                mismatches: 0
            }
        );
        assert_eq!(r.frames.count, 385);
        assert_eq!(r.quantities.len(), 3);
        assert_eq!(r.quantities[0].name, "forces_mn");
        assert_eq!(r.quantities[0].reference_max, 1.3375935475323786e-4);
        assert_eq!(r.quantities[0].reference_tolerance, 0.05);
        assert_eq!(r.typical, "trans_1 row 1002");
        assert_eq!(r.count("step_typical").unwrap(), 3262);
        assert_eq!(r.count("step_worst").unwrap(), 3270);
        assert_eq!(r.worst, "soft: K near singular");
        assert_eq!(r.stack_of("encode").unwrap(), 216);
        assert!(r.count("encode").is_err());
        assert!(r.other.is_empty());
    }

    #[test]
    fn any_failure_fails_the_report() {
        let variants = [
            GOOD.replace("done 0", "done 1"),
            GOOD.replace("done 0\n", ""),
            GOOD.replace("ref 2.0468863439759843e-6 5e-4", "ref 6e-4 5e-4"),
            GOOD.replace("tip_mm 385 host 0e0 0", "tip_mm 385 host 1e-7 0"),
            GOOD.replace("host 0 0 ref 0 0", "host 1 0 ref 0 0"),
            GOOD.replace("frames 385 mismatches 0", "frames 385 mismatches 2"),
            GOOD.replace("validation 14 mismatches 0", "validation 14 mismatches 1"),
            GOOD.replace("method_check 38 38", "method_check 37 38"),
            format!("{GOOD}mismatch step x fx_mn: ...\n"),
            format!("error panic: index out of bounds\n{GOOD}"),
        ];
        for text in variants {
            assert!(!Report::parse(&text).unwrap().passed(), "{text}");
        }
    }

    #[test]
    fn malformed_numbers_are_errors() {
        assert!(Report::parse("count step_typical many").is_err());
        assert!(Report::parse("vectors fx_mn 3 host x 0 ref 0 0").is_err());
    }
}
