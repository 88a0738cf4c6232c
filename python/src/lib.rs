//! `otosense._otosense`: the host crate's calibrate, estimate and evaluate
//! for Python. Inputs come as a path (read by the host's own readers) or as
//! columns (1-D `f64` arrays through numpy's buffer, or text), made into
//! the host's [`Table`]: the same checks, errors and code as the command
//! line, with the GIL released while the core runs. The `otosense` Python
//! package around it makes pandas frames of what this returns.

use std::path::{Path, PathBuf};

use estimator_core::{
    Estimator, Geometry,
    settings::{
        DEFAULT_ADMISSIBLE_RADIUS_MM, DEFAULT_ALARM_Z, DEFAULT_CLEAR_MARGIN_MM, DEFAULT_LEVER_MM,
    },
};
use numpy::{IntoPyArray, PyArray1, PyReadonlyArray1};
use otosense::{
    calibration_file,
    cmd::{
        self,
        estimate::{self, Summary, Zero},
        evaluate,
    },
    error::Error,
    estimates,
    flags::{SettingsArgs, Switch},
    table::{Column, Table},
};
use pyo3::{create_exception, exceptions::PyValueError, prelude::*};

create_exception!(
    _otosense,
    InputError,
    PyValueError,
    "Bad input: the command line's one-line message, naming the file (or \
     `<argument>` for columns), line and column. Attributes: `source`, \
     `line` and `column` (1-based, `None` where unknown)."
);

/// A host error as a Python exception: bad input is [`InputError`], with
/// its place as attributes; a file that cannot be read an `OSError` (its
/// errno's subclass, e.g. `FileNotFoundError`).
fn py_err(py: Python<'_>, e: Error) -> PyErr {
    match &e {
        Error::Input {
            path, line, column, ..
        } => {
            let err = InputError::new_err(e.to_string());
            let value = err.value(py);
            // An exception instance takes attributes.
            let _ = value.setattr("source", path.display().to_string());
            let _ = value.setattr("line", *line);
            let _ = value.setattr("column", *column);
            err
        }
        Error::Io { path, source } => {
            let errno = source.raw_os_error().unwrap_or(0);
            let reason = source.to_string();
            pyo3::exceptions::PyOSError::new_err((errno, reason, path.display().to_string()))
        }
        Error::Device(message) | Error::Stale(message) => {
            pyo3::exceptions::PyRuntimeError::new_err(message.clone())
        }
    }
}

/// One column given by Python.
#[derive(FromPyObject)]
enum ColumnIn<'py> {
    Numbers(PyReadonlyArray1<'py, f64>),
    Text(Vec<String>),
}

/// A table given by Python: a path, or columns `(name, cells)`.
#[derive(FromPyObject)]
enum Source<'py> {
    Path(PathBuf),
    Columns(Vec<(String, ColumnIn<'py>)>),
}

impl Source<'_> {
    /// The table: the file read, or the columns (copied, contiguous) named
    /// `<name>` in errors.
    fn table(self, py: Python<'_>, name: &str) -> PyResult<Table> {
        let columns = match self {
            Self::Path(path) => return Table::read(&path).map_err(|e| py_err(py, e)),
            Self::Columns(columns) => columns,
        };
        let columns = columns
            .into_iter()
            .map(|(n, c)| {
                let c = match c {
                    ColumnIn::Numbers(a) => Column::Numbers(a.as_slice()?.to_vec()),
                    ColumnIn::Text(t) => Column::Text(t),
                };
                Ok((n, c))
            })
            .collect::<PyResult<_>>()?;
        Table::from_columns(Path::new(&format!("<{name}>")), columns).map_err(|e| py_err(py, e))
    }
}

/// The device's settings from the keywords, checked as the device checks them.
fn settings(
    contact_threshold_mn: Option<f32>,
    lever_mm: f32,
    admissible_radius_mm: f32,
    clear_margin_mm: f32,
    alarm_z: f32,
    filter: bool,
) -> PyResult<estimator_core::Settings<f32>> {
    let args = SettingsArgs {
        contact_threshold_mn,
        lever_mm,
        admissible_radius_mm,
        clear_margin_mm,
        alarm_z,
        filter: if filter { Switch::On } else { Switch::Off },
    };
    args.settings().map_err(InputError::new_err)
}

fn zero_of(zero: &str) -> PyResult<Zero> {
    match zero {
        "auto" => Ok(Zero::Auto),
        "off" => Ok(Zero::Off),
        _ => Err(PyValueError::new_err(format!(
            "zero must be 'auto' or 'off', is '{zero}'"
        ))),
    }
}

fn summary_dict(py: Python<'_>, s: &Summary) -> PyResult<Py<PyAny>> {
    let d = pyo3::types::PyDict::new(py);
    d.set_item("rows", s.rows)?;
    d.set_item("faults", s.faults)?;
    d.set_item("alarms", s.alarms)?;
    d.set_item("zeroed", s.zeroed)?;
    Ok(d.into_any().unbind())
}

/// A calibration, checked (the host's reader and checks).
#[pyclass(module = "otosense._otosense", frozen)]
struct Calibration {
    estimator: Estimator<f64>,
    /// Its file, or `<calibration>`: named in errors.
    name: PathBuf,
}

#[pymethods]
impl Calibration {
    /// Reads and checks the calibration file at `path` (TOML, gzip allowed).
    #[staticmethod]
    fn load(py: Python<'_>, path: PathBuf) -> PyResult<Self> {
        let estimator = calibration_file::read(&path).map_err(|e| py_err(py, e))?;
        Ok(Self {
            estimator,
            name: path,
        })
    }

    /// Writes the calibration to `path` as the command line does.
    fn save(&self, py: Python<'_>, path: PathBuf) -> PyResult<()> {
        calibration_file::write(&path, self.estimator.calibration()).map_err(|e| py_err(py, e))
    }

    /// The calibration's id, 8 hex digits, as `flash` prints it.
    #[getter]
    fn id(&self) -> String {
        format!("{:08x}", self.estimator.calibration().id)
    }

    /// The number of actuators.
    #[getter]
    fn actuators(&self) -> usize {
        self.estimator.len()
    }

    /// Each actuator's error-model levels (volumes of the loading tests).
    #[getter]
    fn levels(&self) -> Vec<usize> {
        let actuators = &self.estimator.calibration().actuators;
        actuators.iter().map(|a| a.error_model.len()).collect()
    }

    /// The calibration file's text.
    fn to_toml(&self) -> PyResult<String> {
        calfile::to_toml(self.estimator.calibration())
            .map_err(|e| PyValueError::new_err(format!("cannot write calibration: {e}")))
    }

    fn __repr__(&self) -> String {
        format!(
            "Calibration(id='{}', actuators={}, levels={:?})",
            self.id(),
            self.actuators(),
            self.levels()
        )
    }

    /// Estimates a trial given as columns; returns the estimates file's
    /// column names, its columns but `status` (as `f64`), the status
    /// words, and the summary. `progress(rows_done)` is called now and then.
    #[pyo3(signature = (
        trial, zero = "auto", progress = None, *,
        contact_threshold_mn = None,
        lever_mm = DEFAULT_LEVER_MM as f32,
        admissible_radius_mm = DEFAULT_ADMISSIBLE_RADIUS_MM as f32,
        clear_margin_mm = DEFAULT_CLEAR_MARGIN_MM as f32,
        alarm_z = DEFAULT_ALARM_Z as f32,
        filter = true,
    ))]
    #[allow(clippy::too_many_arguments)]
    fn estimate_columns<'py>(
        &self,
        py: Python<'py>,
        trial: Source<'py>,
        zero: &str,
        progress: Option<Py<PyAny>>,
        contact_threshold_mn: Option<f32>,
        lever_mm: f32,
        admissible_radius_mm: f32,
        clear_margin_mm: f32,
        alarm_z: f32,
        filter: bool,
    ) -> PyResult<EstimatesOut<'py>> {
        let settings = settings(
            contact_threshold_mn,
            lever_mm,
            admissible_radius_mm,
            clear_margin_mm,
            alarm_z,
            filter,
        )?;
        let zero = zero_of(zero)?;
        let table = trial.table(py, "trial")?;
        let estimator = self.single_precision(py)?;
        let out = py
            .detach(|| {
                let mut report = |done: u64| {
                    if let Some(p) = &progress {
                        Python::attach(|py| {
                            // A failing progress callback does not stop the estimate.
                            let _ = p.call1(py, (done,));
                        });
                    }
                };
                estimate::columns::estimate(estimator, &table, &settings, zero, &mut report)
            })
            .map_err(|e| py_err(py, e))?;
        let numbers = out
            .numbers
            .into_iter()
            .map(|c| c.into_pyarray(py))
            .collect();
        let summary = summary_dict(py, &out.summary)?;
        Ok((out.names, numbers, out.status.into_pyarray(py), summary))
    }

    /// Estimates the trial file `input` into the estimates file `output`
    /// exactly as the command line does; returns the summary.
    #[pyo3(signature = (
        input, output, zero = "auto", *,
        contact_threshold_mn = None,
        lever_mm = DEFAULT_LEVER_MM as f32,
        admissible_radius_mm = DEFAULT_ADMISSIBLE_RADIUS_MM as f32,
        clear_margin_mm = DEFAULT_CLEAR_MARGIN_MM as f32,
        alarm_z = DEFAULT_ALARM_Z as f32,
        filter = true,
    ))]
    #[allow(clippy::too_many_arguments)]
    fn estimate_file(
        &self,
        py: Python<'_>,
        input: PathBuf,
        output: PathBuf,
        zero: &str,
        contact_threshold_mn: Option<f32>,
        lever_mm: f32,
        admissible_radius_mm: f32,
        clear_margin_mm: f32,
        alarm_z: f32,
        filter: bool,
    ) -> PyResult<Py<PyAny>> {
        let settings = settings(
            contact_threshold_mn,
            lever_mm,
            admissible_radius_mm,
            clear_margin_mm,
            alarm_z,
            filter,
        )?;
        let zero = zero_of(zero)?;
        let estimator = self.single_precision(py)?;
        let summary = py
            .detach(|| estimate::estimate_with(estimator, &input, &output, &settings, zero))
            .map_err(|e| py_err(py, e))?;
        summary_dict(py, &summary)
    }
}

/// What [`Calibration::estimate_columns`] returns.
type EstimatesOut<'py> = (
    Vec<String>,
    Vec<Bound<'py, PyArray1<f64>>>,
    Bound<'py, PyArray1<u32>>,
    Py<PyAny>,
);

impl Calibration {
    fn single_precision(&self, py: Python<'_>) -> PyResult<Estimator<f32>> {
        estimate::single_precision(self.estimator.calibration(), &self.name)
            .map_err(|e| py_err(py, e))
    }
}

/// Fits a calibration to the characterisation (each a path or columns);
/// `geometry`: the robot's geometry file, default the paper's robot.
#[pyfunction]
#[pyo3(signature = (inflation, loading, geometry = None))]
fn calibrate(
    py: Python<'_>,
    inflation: Source<'_>,
    loading: Source<'_>,
    geometry: Option<PathBuf>,
) -> PyResult<Calibration> {
    let inflation = inflation.table(py, "inflation")?;
    let loading = loading.table(py, "loading")?;
    let (calibration, _) = py
        .detach(|| cmd::calibrate::fit(&inflation, &loading, geometry.as_deref()))
        .map_err(|e| py_err(py, e))?;
    let name = PathBuf::from("<calibration>");
    // `fit` checked it; this only builds the estimator.
    let estimator = Estimator::new(calibration)
        .map_err(|e| InputError::new_err(format!("<calibration>: {e}")))?;
    Ok(Calibration { estimator, name })
}

/// `evaluate --json` of the estimates against the reference (each a path
/// or columns); the geometry is the calibration's, else the paper's robot.
#[pyfunction]
#[pyo3(signature = (
    estimates, reference, calibration = None, *,
    contact_threshold_mn = None,
    lever_mm = DEFAULT_LEVER_MM as f32,
    admissible_radius_mm = DEFAULT_ADMISSIBLE_RADIUS_MM as f32,
    clear_margin_mm = DEFAULT_CLEAR_MARGIN_MM as f32,
    alarm_z = DEFAULT_ALARM_Z as f32,
    filter = true,
))]
#[allow(clippy::too_many_arguments)]
fn evaluate_json(
    py: Python<'_>,
    estimates: Source<'_>,
    reference: Source<'_>,
    calibration: Option<&Calibration>,
    contact_threshold_mn: Option<f32>,
    lever_mm: f32,
    admissible_radius_mm: f32,
    clear_margin_mm: f32,
    alarm_z: f32,
    filter: bool,
) -> PyResult<String> {
    let settings = settings(
        contact_threshold_mn,
        lever_mm,
        admissible_radius_mm,
        clear_margin_mm,
        alarm_z,
        filter,
    )?;
    let est = estimates.table(py, "estimates")?;
    let refr = reference.table(py, "reference")?;
    let geometry = calibration.map_or_else(Geometry::paper, |c| c.estimator.geometry().clone());
    let e = py
        .detach(|| evaluate::compare(&est, &refr, &geometry, &settings))
        .map_err(|e| py_err(py, e))?;
    serde_json::to_string(&e).map_err(|e| PyValueError::new_err(e.to_string()))
}

/// The `status` cell of each status word.
#[pyfunction]
fn status_names(words: Vec<u32>) -> Vec<String> {
    words
        .into_iter()
        .map(|w| {
            let mut cell = Vec::new();
            estimates::push_status(&mut cell, w);
            String::from_utf8_lossy(&cell).into_owned()
        })
        .collect()
}

/// Panics inside a worker thread with the GIL released, as a bug in the
/// core would: for the test that it becomes a Python exception.
#[cfg(feature = "test-hooks")]
#[pyfunction]
fn _panic_for_test(py: Python<'_>) -> u8 {
    py.detach(|| {
        let worker = std::thread::spawn(|| -> u8 { panic!("a panic on purpose (test hook)") });
        // As rayon does: the worker's panic goes on in the caller.
        worker
            .join()
            .unwrap_or_else(|payload| std::panic::resume_unwind(payload))
    })
}

#[pymodule]
fn _otosense(m: &Bound<'_, PyModule>) -> PyResult<()> {
    m.add("InputError", m.py().get_type::<InputError>())?;
    m.add_class::<Calibration>()?;
    m.add_function(wrap_pyfunction!(calibrate, m)?)?;
    m.add_function(wrap_pyfunction!(evaluate_json, m)?)?;
    m.add_function(wrap_pyfunction!(status_names, m)?)?;
    #[cfg(feature = "test-hooks")]
    m.add_function(wrap_pyfunction!(_panic_for_test, m)?)?;
    Ok(())
}
