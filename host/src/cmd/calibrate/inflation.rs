//! Reading the free-inflation characterisation (docs/interfaces.md,
//! "Inflation characterisation") in either layout: the long format, one
//! actuator per row, or the monitor's own recording, every actuator in
//! every row. Both give each actuator's samples in time order, so the fit
//! finds the same sweeps (0 → max → 0, delimited by the return to zero)
//! in either.

use std::collections::BTreeMap;

use estimator_core::{MAX_ACTUATORS, fit::InflationSample};

use crate::{
    error::{Error, Result},
    table::Table,
};

/// At or below this share of an actuator's largest volume it is at rest
/// (the fit's own sweep boundary).
const REST_SHARE: f64 = 0.01;
/// Rest samples kept per swept sample, at most. A recording of sweeps in
/// turn holds each actuator at zero while the others are swept (5/6 of its
/// rows on the paper's robot). Kept whole, that rest outweighs the sweeps:
/// the noise floor (a quantile of all residuals) falls by 15–20 % and the
/// cross-validation, scored mostly at zero, picks other segment counts. A
/// quarter leaves a long file's own rest untouched (the sample has 0.16 per
/// swept sample), so the same sweeps give the same calibration in either
/// layout.
const REST_PER_SWEPT: f64 = 0.25;

/// Each actuator's free-inflation samples in time order, from either layout.
pub fn samples(table: &Table) -> Result<BTreeMap<usize, Vec<InflationSample>>> {
    if table.header.find("actuator").is_some() {
        let columns = ["volume_ul", "pressure_kpa", "t_s"];
        return super::by_actuator(table, &columns, |v| InflationSample {
            t_s: v[2],
            volume_ul: v[0],
            pressure_kpa: v[1],
        });
    }
    let columns = recording_columns(table)?;
    let time = table.header.find("t_s");
    let mut groups = BTreeMap::new();
    for (i, &(v, p)) in columns.iter().enumerate() {
        groups.insert(i + 1, thin_rest(column_samples(table, time, v, p)?));
    }
    Ok(groups)
}

/// The `(v{i}_ul, p{i}_kpa)` column indices of a monitor recording, for
/// actuators 1..n (n: the longest unbroken run of either).
fn recording_columns(table: &Table) -> Result<Vec<(usize, usize)>> {
    let header = &table.header;
    let run = |name: fn(usize) -> String| {
        (1..)
            .take_while(|&i| header.find(&name(i)).is_some())
            .count()
    };
    let volume = |i: usize| format!("v{i}_ul");
    let pressure = |i: usize| format!("p{i}_kpa");
    let n = run(volume).max(run(pressure));
    if n == 0 {
        let message = "neither an 'actuator' column (the long format) nor 'v1_ul' and \
                       'p1_kpa' (a monitor recording)";
        return Err(Error::input(&table.path, Some(1), None, message));
    }
    if n > MAX_ACTUATORS {
        let message = format!("{n} actuators' columns, at most {MAX_ACTUATORS} are supported");
        return Err(Error::input(&table.path, Some(1), None, message));
    }
    (1..=n)
        .map(|i| Ok((header.require(&volume(i))?, header.require(&pressure(i))?)))
        .collect()
}

/// One actuator's samples: every row where both its cells hold a reading
/// (its time from `t_s` where there is one).
fn column_samples(
    table: &Table,
    t: Option<usize>,
    v: usize,
    p: usize,
) -> Result<Vec<InflationSample>> {
    let mut samples = Vec::with_capacity(table.len());
    for row in 0..table.len() {
        let (Some(volume_ul), Some(pressure_kpa)) =
            (finite(table, row, v)?, finite(table, row, p)?)
        else {
            continue;
        };
        let t_s = match t {
            Some(t) => finite(table, row, t)?.unwrap_or(f64::NAN),
            None => f64::NAN,
        };
        samples.push(InflationSample {
            t_s,
            volume_ul,
            pressure_kpa,
        });
    }
    Ok(samples)
}

/// A cell's number; empty is `None` (a missing reading), and a number that
/// is not finite is bad input at its place.
fn finite(table: &Table, row: usize, field: usize) -> Result<Option<f64>> {
    let x = table.cell(row, field)?;
    if x.is_some_and(|x| !x.is_finite()) {
        let line = table.line(row);
        let name = table.header.names().get(field).cloned().unwrap_or_default();
        let message = format!("'{name}' is not a finite number");
        return Err(Error::input(
            &table.path,
            line,
            Some(field as u64 + 1),
            message,
        ));
    }
    Ok(x)
}

/// Thins the samples at rest evenly (every k-th) down to
/// [`REST_PER_SWEPT`] of the swept ones. The first and last sample of
/// every stretch at rest stay, so a sweep still starts and ends at zero
/// where it did.
fn thin_rest(samples: Vec<InflationSample>) -> Vec<InflationSample> {
    let max_volume_ul = samples.iter().map(|s| s.volume_ul).fold(0.0, f64::max);
    let at_rest = |s: &InflationSample| s.volume_ul <= REST_SHARE * max_volume_ul;
    let rest = samples.iter().filter(|s| at_rest(s)).count();
    let budget = (REST_PER_SWEPT * (samples.len() - rest) as f64).floor() as usize;
    if rest <= budget || budget == 0 {
        return samples;
    }
    let stride = rest.div_ceil(budget);
    let mut kept = Vec::with_capacity(samples.len());
    let mut seen = 0;
    for (k, s) in samples.iter().enumerate() {
        let edge = |j: Option<usize>| j.and_then(|j| samples.get(j)).is_none_or(|n| !at_rest(n));
        let keep = !at_rest(s) || {
            seen += 1;
            seen % stride == 0 || edge(k.checked_sub(1)) || edge(Some(k + 1))
        };
        if keep {
            kept.push(*s);
        }
    }
    kept
}

#[cfg(test)]
mod tests {
    use std::path::Path;

    use super::*;

    fn table(dir: &Path, text: &str) -> Result<Table> {
        let path = dir.join("inflation.csv");
        std::fs::write(&path, text).unwrap();
        Table::read(&path)
    }

    fn read(text: &str) -> Result<BTreeMap<usize, Vec<InflationSample>>> {
        let dir = tempfile::tempdir().unwrap();
        samples(&table(dir.path(), text)?)
    }

    fn pairs(samples: &[InflationSample]) -> Vec<(f64, f64)> {
        samples
            .iter()
            .map(|s| (s.volume_ul, s.pressure_kpa))
            .collect()
    }

    /// `(line, column, message)` of a bad-input error.
    fn place(e: Error) -> (Option<u64>, Option<u64>, String) {
        let (line, column, message) = e.input_place().expect("bad input");
        (line, column, message.to_string())
    }

    #[test]
    fn a_recording_gives_each_actuator_its_columns_in_row_order() {
        // Columns in any order; seq, t_s, status and unknown ones ignored,
        // volume_out_of_range included.
        let text = "p2_kpa,seq,v1_ul,t_s,p1_kpa,v2_ul,status,x\n\
                    120,0,10,0.0,110,20,volume_out_of_range,a\n\
                    121,1,11,0.005,111,21,ok,b\n";
        let groups = read(text).unwrap();
        assert_eq!(groups.len(), 2);
        assert_eq!(pairs(&groups[&1]), [(10.0, 110.0), (11.0, 111.0)]);
        assert_eq!(pairs(&groups[&2]), [(20.0, 120.0), (21.0, 121.0)]);
    }

    #[test]
    fn a_missing_reading_gives_no_sample_for_that_actuator_only() {
        let text = "seq,t_s,v1_ul,v2_ul,p1_kpa,p2_kpa,status\n\
                    0,0.0,10,20,110,,sensor_fault\n\
                    1,0.1,,21,111,121,pump_stale\n\
                    2,0.2,12,22,112,122,ok\n";
        let groups = read(text).unwrap();
        assert_eq!(pairs(&groups[&1]), [(10.0, 110.0), (12.0, 112.0)]);
        assert_eq!(pairs(&groups[&2]), [(21.0, 121.0), (22.0, 122.0)]);
    }

    #[test]
    fn an_actuator_without_any_reading_is_still_there_to_be_refused() {
        let groups = read("v1_ul,v2_ul,p1_kpa,p2_kpa\n10,20,110,\n").unwrap();
        assert_eq!(groups.keys().copied().collect::<Vec<_>>(), [1, 2]);
        assert!(groups[&2].is_empty());
    }

    #[test]
    fn an_actuator_column_means_the_long_format() {
        let text = "t_s,actuator,volume_ul,pressure_kpa,v1_ul,p1_kpa\n0,2,5,105,1,1\n";
        let groups = read(text).unwrap();
        assert_eq!(groups.keys().copied().collect::<Vec<_>>(), [2]);
        assert_eq!(pairs(&groups[&2]), [(5.0, 105.0)]);
    }

    #[test]
    fn a_header_of_neither_layout_is_refused_at_line_1() {
        let (line, column, message) =
            place(read("t_s,volume_ul,pressure_kpa\n0,1,2\n").unwrap_err());
        assert_eq!((line, column), (Some(1), None));
        assert!(
            message.contains("'actuator'") && message.contains("'v1_ul'"),
            "{message}"
        );
        let (line, _, message) = place(read("v1_ul,v2_ul,p1_kpa\n1,2,3\n").unwrap_err());
        assert_eq!(
            (line, message.as_str()),
            (Some(1), "missing column 'p2_kpa'")
        );
    }

    #[test]
    fn a_bad_cell_is_named_by_line_and_column() {
        let header = "seq,v1_ul,p1_kpa\n0,1,101\n";
        let (line, column, message) = place(read(&format!("{header}1,2,abc\n")).unwrap_err());
        assert_eq!((line, column), (Some(3), Some(3)));
        assert!(message.contains("malformed number 'abc'"), "{message}");
        let (line, column, message) = place(read(&format!("{header}1,inf,101\n")).unwrap_err());
        assert_eq!((line, column), (Some(3), Some(2)));
        assert_eq!(message, "'v1_ul' is not a finite number");
    }

    fn sample(volume_ul: f64) -> InflationSample {
        InflationSample {
            t_s: 0.0,
            volume_ul,
            pressure_kpa: 100.0 + volume_ul,
        }
    }

    /// `rest` samples at zero, then a sweep of `swept` samples above rest.
    fn rest_then_sweep(rest: usize, swept: usize) -> Vec<InflationSample> {
        let up = (0..swept).map(|k| sample(100.0 * (1.0 + k.min(swept - k) as f64)));
        (0..rest).map(|_| sample(0.0)).chain(up).collect()
    }

    #[test]
    fn rest_within_a_quarter_of_the_sweeps_is_kept_whole() {
        let samples = rest_then_sweep(25, 100);
        assert_eq!(thin_rest(samples.clone()), samples);
    }

    #[test]
    fn long_rest_is_thinned_evenly_keeping_every_stretchs_ends() {
        // 100 at rest, 40 swept, 500 at rest, 40 swept, 100 at rest.
        let mut samples = rest_then_sweep(100, 40);
        samples.extend(rest_then_sweep(500, 40));
        samples.extend((0..100).map(|_| sample(0.0)));
        let kept = thin_rest(samples.clone());
        let swept: Vec<_> = samples.iter().filter(|s| s.volume_ul > 0.0).collect();
        let kept_swept: Vec<_> = kept.iter().filter(|s| s.volume_ul > 0.0).collect();
        assert_eq!(kept_swept, swept, "every swept sample, in order");
        // 700 at rest against a budget of 20: every 35th, plus the ends.
        let rest = kept.len() - swept.len();
        assert!((20..=20 + 6).contains(&rest), "{rest} kept at rest");
        // Each stretch still starts and ends at rest where it did.
        assert_eq!(kept[0].volume_ul, 0.0);
        assert_eq!(kept.last().unwrap().volume_ul, 0.0);
        let stretches = kept
            .windows(2)
            .filter(|w| w[0].volume_ul > 0.0 && w[1].volume_ul == 0.0)
            .count();
        assert_eq!(stretches, 2);
        let second = kept.iter().position(|s| s.volume_ul > 0.0).unwrap() + 40;
        assert!(kept[second..].iter().take(3).all(|s| s.volume_ul == 0.0));
    }
}
