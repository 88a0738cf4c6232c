//! What the system tests total over a robot's trials: each quantity's mean
//! absolute error weighted by rows, contact accuracy and the bound's
//! alarms, from `evaluate`'s evaluations.

use std::{
    collections::BTreeMap,
    path::{Path, PathBuf},
};

use otosense::cmd::evaluate::Evaluation;

/// Per quantity, the absolute errors summed over rows and the rows; the
/// contact rows right and all; the bound's alarm counts.
#[derive(Debug, Default, Clone)]
pub struct Errors {
    mae: BTreeMap<String, (f64, f64)>,
    contact: (f64, f64),
    /// Rows whose true tip is beyond the radius.
    pub unsafe_rows: usize,
    /// Of those, rows without the alarm.
    pub missed: usize,
    /// Rows 0.25 mm or more inside.
    pub inside: usize,
    /// Of those, rows with the alarm.
    pub false_alarms: usize,
}

impl Errors {
    /// The mean absolute error of quantity `q` (`tip_mm` the tip's), NaN
    /// where no trial had it.
    pub fn mae(&self, q: &str) -> f64 {
        self.mae.get(q).map_or(f64::NAN, |(sum, n)| sum / n)
    }

    /// Adds one trial's evaluation.
    pub fn add(&mut self, e: &Evaluation) {
        let n = e.rows as f64;
        let mut add = |q: &str, mae: f64| {
            let slot = self.mae.entry(q.to_string()).or_default();
            slot.0 += mae * n;
            slot.1 += n;
        };
        for (q, m) in &e.quantities {
            add(q, m.mae);
        }
        if let Some(t) = e.tip {
            add("tip_mm", t.mae);
        }
        if let Some(c) = e.contact_accuracy {
            self.contact.0 += c * n;
            self.contact.1 += n;
        }
        if let Some(a) = e.alarm {
            self.unsafe_rows += a.unsafe_rows;
            self.missed += a.missed;
            self.inside += a.inside_rows;
            self.false_alarms += a.false_alarms;
        }
    }

    /// The share of contact rows right (0 without any).
    pub fn contact_accuracy(&self) -> f64 {
        self.contact.0 / self.contact.1.max(1.0)
    }

    /// The share of rows 0.25 mm or more inside with the alarm.
    pub fn false_share(&self) -> f64 {
        self.false_alarms as f64 / self.inside.max(1) as f64
    }
}

/// A directory for robot `name` under `root`, its name made a file name.
pub fn robot_dir(root: &Path, name: &str) -> PathBuf {
    let clean: String = name
        .chars()
        .map(|c| if c.is_alphanumeric() { c } else { '_' })
        .collect();
    let dir = root.join(clean);
    std::fs::create_dir_all(&dir).expect("a robot's directory");
    dir
}
