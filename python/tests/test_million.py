"""A million rows and more, from numpy arrays: every row estimated, in
order, the pieces estimated in parallel joining as one trial."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

import otosense
from conftest import SAMPLE, read


def tiled(rows: int) -> dict:
    """rot_1's readings repeated to `rows` rows, time running on."""
    trial = read(SAMPLE / "rot_1.csv.gz")
    n = len(trial)
    reps = -(-rows // n)
    out = {c: np.tile(trial[c].to_numpy(), reps)[:rows] for c in trial.columns if c[0] in "vp"}
    out["t_s"] = np.arange(rows) * 0.005
    return out


def test_a_million_rows_from_arrays(cal_file: Path) -> None:
    rows = otosense.PROGRESS_ROWS + 1
    trial = tiled(rows)
    cal = otosense.Calibration.load(cal_file)
    done = []
    names, numbers, words, summary = cal._core.estimate_columns(
        list(trial.items()), "auto", done.append
    )
    assert summary["rows"] == rows and len(words) == rows
    assert all(len(c) == rows for c in numbers)
    assert done == sorted(done) and done[-1] == rows, "progress in order, to the end"
    frame = cal.estimate(trial)
    assert len(frame) == rows
    assert np.array_equal(frame["t_s"].to_numpy(), trial["t_s"])
    # The first tile is rot_1 itself: its estimates are rot_1's.
    n = len(read(SAMPLE / "rot_1.csv.gz"))
    alone = cal.estimate({k: v[:n] for k, v in trial.items()})
    for c in alone.columns:
        a, b = frame[c].iloc[:n].to_numpy(), alone[c].to_numpy()
        if a.dtype.kind == "f":
            assert ((a == b) | (np.isnan(a) & np.isnan(b))).all(), c
        else:
            assert (a.astype(str) == b.astype(str)).all(), c
    # Each row's own forces (the filter off: on, they carry the rows'
    # history without end) depend on its reading and the few before it
    # only: every later tile, past those, repeats the first, across the
    # pieces' joins (the pieces do not line up with the tiles).
    lead = 64
    f = cal.estimate(trial, filter=False)["f1_mn"].to_numpy()
    first = f[lead:n]
    for start in range(n, rows - n, n * 37):
        later = f[start + lead : start + n]
        assert ((later == first) | (np.isnan(later) & np.isnan(first))).all(), start


def test_the_progress_bar_shows_past_a_million_rows(cal_file: Path, capsys: pytest.CaptureFixture) -> None:
    import tqdm  # noqa: F401  (run.sh installs it)
    cal = otosense.Calibration.load(cal_file)
    cal.estimate(tiled(otosense.PROGRESS_ROWS + 1))
    assert "estimate" in capsys.readouterr().err
    cal.estimate(tiled(1000))
    assert capsys.readouterr().err == ""
