"""otosense in Python: calibrate, estimate and evaluate a fluid-driven soft
robot's intrinsic force sensing from pandas and numpy.

Every function runs the ``otosense`` command line's own Rust code (the host
crate and ``estimator-core``), so the results equal the command line's on
the same input, and bad input raises :class:`InputError` with the command
line's one-line message.

Tables (``inflation``, ``loading``, ``trial``, ``estimates``, ``reference``)
are given as a path (CSV, gzip allowed), a pandas DataFrame, or a dict of
1-D numpy arrays, with the columns of the command line's files
(docs/interfaces.md). Numbers go to Rust as contiguous ``float64``; NaN is
an empty cell. For columns, an error names ``<trial>`` (or the argument's
name) and the line and column the table would have as a CSV file
(``df.to_csv(index=False)``: row ``r`` is line ``r + 2``).

Settings are keywords with the command line flags' names, the device's
defaults where not given:

- ``contact_threshold_mn``: contact threshold for every actuator, mN
  (default: each actuator's calibrated noise floor);
- ``lever_mm``: the needle tip's distance beyond the robot's centre, mm;
- ``admissible_radius_mm``: tip deflection above which the alarm is raised, mm;
- ``clear_margin_mm``: the alarm falls only with the tip this far inside, mm;
- ``alarm_z``: the alarm's confidence in standard deviations of the tip;
- ``filter``: ``True`` (the default) uses the rows' history, ``False`` gives
  each row's own estimate (``--filter off``).
"""

from __future__ import annotations

import json
import os
import tempfile
from collections.abc import Mapping
from pathlib import Path
from typing import Any, Dict, List, Optional, Tuple, Union

import numpy as np
import pandas as pd

from . import _otosense
from ._otosense import InputError

__all__ = ["Calibration", "InputError", "calibrate", "evaluate"]

Table = Union[str, "os.PathLike[str]", pd.DataFrame, Mapping[str, Any]]
"""A path, a DataFrame, or a dict of 1-D arrays."""

#: Estimates of more rows than this show a progress bar (if tqdm is installed).
PROGRESS_ROWS = 1_000_000

_Columns = List[Tuple[str, Union[np.ndarray, List[str]]]]


def _input_error(name: str, message: str) -> InputError:
    e = InputError(f"<{name}>: {message}")
    e.source, e.line, e.column = f"<{name}>", None, None
    return e


def _text(values: Any) -> List[str]:
    """Cells as text, as a file has them (missing: an empty cell)."""
    s = pd.Series(values, dtype=object)
    return s.where(s.notna(), "").astype(str).tolist()


def _column(values: Any, name: str, key: str) -> Union[np.ndarray, List[str]]:
    """A column as contiguous float64 (numbers, booleans as 0/1, missing
    as NaN), or as text if it is not numbers."""
    if isinstance(values, pd.Series):
        if pd.api.types.is_numeric_dtype(values.dtype) or pd.api.types.is_bool_dtype(values.dtype):
            return np.ascontiguousarray(values.to_numpy(dtype=np.float64, na_value=np.nan))
        return _text(values)
    a = np.asarray(values)
    if a.ndim != 1:
        raise _input_error(name, f"column '{key}' is not 1-D (shape {a.shape})")
    if a.dtype.kind in "biuf":
        return np.ascontiguousarray(a, dtype=np.float64)
    return _text(a)


def _source(data: Table, name: str) -> Union[str, _Columns]:
    """A path as it is, a DataFrame or a dict as its columns."""
    if isinstance(data, (str, os.PathLike)):
        return os.fspath(data)
    if isinstance(data, pd.DataFrame):
        items = [(str(k), data.iloc[:, i]) for i, k in enumerate(data.columns)]
    elif isinstance(data, Mapping):
        items = [(str(k), v) for k, v in data.items()]
    else:
        raise TypeError(
            f"{name}: a path, a pandas DataFrame or a dict of 1-D numpy arrays, "
            f"not {type(data).__name__}"
        )
    return [(k, _column(v, name, k)) for k, v in items]


#: pandas before 3 reads numbers exactly (the double nearest the decimal) only when asked.
_EXACT = {"float_precision": "round_trip"} if int(pd.__version__.split(".")[0]) < 3 else {}


def _typed(frame: pd.DataFrame) -> pd.DataFrame:
    """The estimates' types, as the file's cells read: contact as float
    (0, 1, NaN where the force is unknown), alarm as 0 or 1 (uint8, so that
    ``to_csv`` writes a file the command line reads), status as a category."""
    for c in frame.columns:
        if c[:1] == "c" and c[1:].isdigit():
            frame[c] = frame[c].astype(np.float64)
    frame["alarm"] = frame["alarm"].astype(np.uint8)
    frame["status"] = frame["status"].astype("category")
    return frame


def _rows(columns: _Columns) -> int:
    return len(columns[0][1]) if columns else 0


class Calibration:
    """A robot's calibration, as ``otosense calibrate`` writes it and
    ``estimate``, ``flash`` and the device take it."""

    __slots__ = ("_core",)

    def __init__(self, core: _otosense.Calibration) -> None:
        self._core = core

    @classmethod
    def load(cls, path: Union[str, "os.PathLike[str]"]) -> "Calibration":
        """Reads and checks the calibration file at ``path`` (TOML, gzip allowed)."""
        return cls(_otosense.Calibration.load(os.fspath(path)))

    def save(self, path: Union[str, "os.PathLike[str]"]) -> None:
        """Writes the calibration file, as ``otosense calibrate -o`` does."""
        self._core.save(os.fspath(path))

    @property
    def id(self) -> str:
        """The calibration's id, 8 hex digits, as ``flash`` prints it."""
        return self._core.id

    @property
    def actuators(self) -> int:
        """The number of actuators."""
        return self._core.actuators

    @property
    def levels(self) -> List[int]:
        """Each actuator's error-model levels (the loading volumes)."""
        return self._core.levels

    def to_toml(self) -> str:
        """The calibration file's text."""
        return self._core.to_toml()

    def __repr__(self) -> str:
        return repr(self._core)

    def estimate(self, trial: Table, zero: str = "auto", **settings: Union[float, bool, None]) -> pd.DataFrame:
        """Estimates every row of ``trial``: ``otosense estimate``.

        ``trial`` has ``t_s`` (s), ``v1_ul``.. (pump volumes, µL) and
        ``p1_kpa``.. (absolute pressures, kPa) for every actuator, and may
        have a recording's ``seq`` and ``status``. ``zero="auto"`` takes
        ambient pressure from the trial's leading zero-volume rows,
        ``"off"`` keeps it as calibrated. Settings: see the module.

        Returns the estimates file's columns: ``t_s``; ``c1``.. contact
        (0/1, NaN where the force is unknown); ``f1_mn``.. actuator forces
        (mN); ``fx_mn``, ``fy_mn`` (mN), ``tx_nmm``, ``ty_nmm`` (N·mm),
        ``dx_mm``, ``dy_mm`` (mm), ``thx_deg``, ``thy_deg`` (°); ``tip_mm``
        (mm); ``alarm`` (0 or 1, the device's rule and latch); ``status``;
        ``tip_bound_mm`` (95 % bound, mm) and the standard deviations
        (``*_sd_*``, same units). Each number is the command line's cell
        (rounded as the file writes it). ``frame.attrs["summary"]`` holds
        the rows, faults, alarms and rows zeroed.
        """
        source = _source(trial, "trial")
        if isinstance(source, str):
            with tempfile.TemporaryDirectory() as d:
                out = Path(d) / "estimates.csv"
                summary = self._core.estimate_file(source, os.fspath(out), zero, **settings)
                frame = pd.read_csv(out, dtype={"status": str}, **_EXACT)
        else:
            names, numbers, words, summary = self._run(source, zero, settings)
            codes, names_of = _status_codes(words)
            cells: Dict[str, Any] = {}
            it = iter(numbers)
            for name in names:
                cells[name] = pd.Categorical.from_codes(codes, names_of) if name == "status" else next(it)
            frame = pd.DataFrame(cells, copy=False)
        frame = _typed(frame)
        frame.attrs["summary"] = summary
        return frame

    def _run(self, columns: _Columns, zero: str, settings: Dict[str, Union[float, bool, None]]) -> Any:
        rows = _rows(columns)
        bar = _progress_bar(rows)
        if bar is None:
            return self._core.estimate_columns(columns, zero, None, **settings)
        try:
            return self._core.estimate_columns(columns, zero, lambda done: bar.update(done - bar.n), **settings)
        finally:
            bar.close()


def _progress_bar(rows: int) -> Any:
    """A tqdm bar over ``rows``, if there are more than PROGRESS_ROWS and tqdm is installed."""
    if rows <= PROGRESS_ROWS:
        return None
    try:
        from tqdm.auto import tqdm
    except ImportError:
        return None
    return tqdm(total=rows, unit="row", desc="estimate")


def _status_codes(words: np.ndarray) -> Tuple[np.ndarray, List[str]]:
    """Category codes of the status words, and each category's cell."""
    unique, codes = np.unique(words, return_inverse=True)
    return codes.reshape(-1), _otosense.status_names(unique.tolist())


def calibrate(inflation: Table, loading: Table, geometry: Union[None, str, "os.PathLike[str]"] = None) -> Calibration:
    """Fits a calibration: ``otosense calibrate``.

    ``inflation``: the free-inflation sweeps, long (``t_s`` s, ``actuator``,
    ``volume_ul`` µL, ``pressure_kpa`` kPa absolute) or a monitor recording
    (``v1_ul``.., ``p1_kpa``..). ``loading``: the loading tests (``t_s``,
    ``actuator``, ``volume_ul`` µL, ``pressure_kpa`` kPa, ``force_mn`` mN,
    ``compression_mm`` mm). ``geometry``: the robot's geometry file
    (``phi_deg``, ``z_mm``), default the paper's six-actuator robot.
    """
    geometry_path = None if geometry is None else os.fspath(geometry)
    core = _otosense.calibrate(_source(inflation, "inflation"), _source(loading, "loading"), geometry_path)
    return Calibration(core)


def evaluate(
    estimates: Table,
    reference: Table,
    calibration: Union[None, Calibration, str, "os.PathLike[str]"] = None,
    **settings: Union[float, bool, None],
) -> Dict[str, Any]:
    """Compares estimates with a trial's reference: ``otosense evaluate --json``.

    ``estimates``: :meth:`Calibration.estimate`'s frame or an estimates
    file; ``reference``: the trial with its reference columns (``f1_mn``..
    mN, or the wrench ``fx_mn``, ``fy_mn`` mN, ``tx_nmm``, ``ty_nmm``
    N·mm; ``dx_mm``, ``dy_mm`` mm, ``thx_deg``, ``thy_deg`` °), row for
    row. ``calibration`` gives the geometry that splits a reference wrench
    into actuator forces (default the paper's robot); ``lever_mm`` and
    ``admissible_radius_mm`` judge the tip and the alarms.

    Returns the same keys and values as ``evaluate --json``: per quantity
    ``{"mae", "sd"}`` (its units), ``contact_accuracy`` (0..1),
    ``tip_mm`` ``{"mae", "sd", "max"}`` (mm), ``tip_bound_mm``
    ``{"coverage", "mean_margin_mm", "rows"}``, and ``alarm``,
    ``point_alarm`` ``{"unsafe_rows", "missed", "inside_rows", "false_alarms"}``.
    """
    if isinstance(calibration, (str, os.PathLike)):
        calibration = Calibration.load(calibration)
    core = None if calibration is None else calibration._core
    text = _otosense.evaluate_json(
        _source(estimates, "estimates"), _source(reference, "reference"), core, **settings
    )
    result: Dict[str, Any] = json.loads(text)
    return result
