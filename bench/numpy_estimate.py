#!/usr/bin/env python3
"""The numpy + pandas peer of `otosense estimate --zero off`.

It does the same job on the same files, vectorised the way a numpy user
would write it (float64 throughout): read the calibration TOML and the
trial CSV, evaluate each actuator's cubic Hermite curves, contact against
the noise floor (or --contact-threshold-mn), forces, wrench w = H f,
K = H diag(k) H^T, the solve u = K^-1 w (numpy's batched solve), the tip
deflection and the alarm, with the same status flags, and write the same
estimates CSV (INTERFACES.md section 3.4). It prints its rows per second, so
that `cargo xtask bench` can set it beside otosense.

    python3 bench/numpy_estimate.py --calibration data/sample/calibration.toml \\
        --input TRIAL.csv -o ESTIMATES.csv [--check OTOSENSE_ESTIMATES.csv]

--check compares the estimates with otosense's for the same trial and exits
1 if they disagree beyond the stated tolerances: the comparison of speed is
only fair if both compute the same thing.

Needs Python >= 3.11 (tomllib), numpy and pandas (pip install numpy pandas).
"""

import argparse
import sys
import time
import tomllib

import numpy as np
import pandas as pd

# INTERFACES.md section 2 defaults and estimator-core's settings.
LEVER_MM = 12.5
ADMISSIBLE_RADIUS_MM = 1.45
MAX_CONDITION = 1e4
# Status bits, in estimator-core's order.
SENSOR_FAULT, VOLUME_OUT_OF_RANGE, ILL_CONDITIONED, NUMERIC_FAULT = 1, 2, 4, 8
FLAG_NAMES = ["sensor_fault", "volume_out_of_range", "ill_conditioned", "numeric_fault"]
# Decimals otosense writes per quantity (host/src/estimates.rs).
DECIMALS = {"force": 3, "torque": 4, "length": 5, "angle": 4}


def curve(c, x):
    """A cubic Hermite curve at x: values and slopes at knots, held
    constant beyond the end knots, NaN for NaN (estimator-core's curve.rs).
    Each segment's cubic in t = (x - knot) / h is tabulated first, so that
    one gather fetches everything a row needs."""
    k = np.asarray(c["knots"], dtype=float)
    y = np.asarray(c["values"], dtype=float)
    m = np.asarray(c["slopes"], dtype=float)
    if len(k) == 1:
        return np.where(np.isnan(x), np.nan, y[0])
    h, dy = np.diff(k), np.diff(y)
    hma, hmb = h * m[:-1], h * m[1:]
    segments = np.column_stack([k[:-1], h, y[:-1], hma, 3.0 * dy - 2.0 * hma - hmb, hma + hmb - 2.0 * dy])
    j = np.clip(np.searchsorted(k, x, side="right") - 1, 0, len(k) - 2)
    xa, h, ya, c1, c2, c3 = segments[j].T
    t = (x - xa) / h
    inner = ya + t * (c1 + t * (c2 + t * c3))
    return np.where(x <= k[0], y[0], np.where(x >= k[-1], y[-1], inner))


def estimate(cal, v, p, threshold_mn=None):
    """Every row of a trial at once: v, p are (rows, n) arrays."""
    acts = cal["actuator"]
    n = len(acts)
    rows = v.shape[0]
    pmin, pmax = cal["sensor_range_kpa"]
    phi = np.radians([a["phi_deg"] for a in acts])
    z = np.array([a["z_mm"] for a in acts])
    # Rows of H^T: [cos phi, sin phi, -z sin phi, z cos phi].
    h = np.stack([np.cos(phi), np.sin(phi), -z * np.sin(phi), z * np.cos(phi)], axis=1)

    with np.errstate(invalid="ignore"):
        valid = np.isfinite(v) & np.isfinite(p) & (p >= pmin) & (p <= pmax)
    lo = np.array([a["volume_range_ul"][0] for a in acts])
    hi = np.array([a["volume_range_ul"][1] for a in acts])
    in_range = (v >= lo) & (v <= hi)
    status = np.where((~valid).any(axis=1), SENSOR_FAULT, 0)
    status |= np.where((valid & ~in_range).any(axis=1), VOLUME_OUT_OF_RANGE, 0)

    ambient = np.array([a["ambient_kpa"] for a in acts])
    col = lambda name: np.column_stack([curve(a[name], v[:, i]) for i, a in enumerate(acts)])
    f_raw = col("transmission_mn_per_kpa") * (p - ambient - col("p_int_gauge_kpa"))
    k = col("stiffness_n_per_mm")
    if threshold_mn is None:
        threshold = np.array([a["noise_floor_mn"] for a in acts])
    else:
        threshold = np.full(n, threshold_mn)
    contact = valid & (f_raw > threshold)
    forces = np.where(valid, np.where(contact, f_raw, 0.0), np.nan)

    ok = (status & SENSOR_FAULT) == 0
    w = np.where(ok[:, None], forces @ h, np.nan)
    # K = H diag(k) H^T for every row: (rows, 4, n) @ (n, 4).
    stiffness = np.matmul((k[:, :, None] * h).transpose(0, 2, 1), h)
    d, l, definite = ldlt(stiffness)
    with np.errstate(invalid="ignore", divide="ignore"):
        bound = 4.0 * (np.einsum("rii->ri", stiffness) * inverse_diagonal(d, l)).sum(axis=1)
        solvable = ok & definite & ~(bound > MAX_CONDITION)
    u = np.full((rows, 4), np.nan)
    u[solvable] = np.linalg.solve(stiffness[solvable], w[solvable][:, :, None] * 1e-3)[:, :, 0]
    ill = ok & ~solvable
    status |= np.where(ill, ILL_CONDITIONED, 0)
    tip = np.hypot(u[:, 0] + LEVER_MM * u[:, 3], u[:, 1] - LEVER_MM * u[:, 2])
    finite = np.isfinite(forces).all(axis=1) & np.isfinite(w).all(axis=1)
    numeric = ok & ~(finite & (ill | np.isfinite(tip)))
    status |= np.where(numeric, NUMERIC_FAULT, 0)
    with np.errstate(invalid="ignore"):
        alarm = (status != 0) | ~(tip <= ADMISSIBLE_RADIUS_MM)
    return {
        "contact": contact,
        "valid": valid,
        "forces": forces,
        "f_raw": f_raw,
        "threshold": threshold,
        "wrench": np.column_stack([w[:, 0], w[:, 1], w[:, 2] * 1e-3, w[:, 3] * 1e-3]),
        "deflection": u,
        "tip": tip,
        "alarm": alarm,
        "status": status,
    }


def ldlt(a):
    """K = L D L^T for a batch of 4x4 matrices, as estimator-core factors
    it, one column of rows per matrix entry: definite where every pivot is
    finite and above 16 eps of its diagonal entry."""
    tol = np.finfo(float).eps * 16.0
    entry = [[np.ascontiguousarray(a[:, i, j]) for j in range(4)] for i in range(4)]
    l = [[None] * 4 for _ in range(4)]
    d = [None] * 4
    definite = np.ones(a.shape[0], dtype=bool)
    with np.errstate(invalid="ignore", divide="ignore"):
        for j in range(4):
            ajj = entry[j][j]
            d[j] = ajj - sum(l[j][k] ** 2 * d[k] for k in range(j))
            definite &= np.isfinite(ajj) & np.isfinite(d[j]) & (d[j] > tol * ajj)
            for i in range(j + 1, 4):
                l[i][j] = (entry[i][j] - sum(l[i][k] * l[j][k] * d[k] for k in range(j))) / d[j]
    return d, l, definite


def inverse_diagonal(d, l):
    """The diagonal of K^-1 = sum_j (L^-1)_ji^2 / d_j, as estimator-core's
    condition bound computes it (M = L^-1 by forward substitution)."""
    m = [[None] * 4 for _ in range(4)]
    for i in range(4):
        for c in range(i):
            m[i][c] = -(l[i][c] + sum(l[i][k] * m[k][c] for k in range(c + 1, i)))
    return np.column_stack([1.0 / d[i] + sum(m[j][i] ** 2 / d[j] for j in range(i + 1, 4)) for i in range(4)])


def table(t, e, n):
    """The estimates file's columns, rounded as otosense writes them."""
    out = {"t_s": t}
    for i in range(n):
        out[f"c{i + 1}"] = pd.arrays.IntegerArray(e["contact"][:, i].astype(np.int8), ~e["valid"][:, i])
    for i in range(n):
        out[f"f{i + 1}_mn"] = np.round(e["forces"][:, i], DECIMALS["force"])
    w, u = e["wrench"], e["deflection"]
    out["fx_mn"] = np.round(w[:, 0], DECIMALS["force"])
    out["fy_mn"] = np.round(w[:, 1], DECIMALS["force"])
    out["tx_nmm"] = np.round(w[:, 2], DECIMALS["torque"])
    out["ty_nmm"] = np.round(w[:, 3], DECIMALS["torque"])
    out["dx_mm"] = np.round(u[:, 0], DECIMALS["length"])
    out["dy_mm"] = np.round(u[:, 1], DECIMALS["length"])
    out["thx_deg"] = np.round(np.degrees(u[:, 2]), DECIMALS["angle"])
    out["thy_deg"] = np.round(np.degrees(u[:, 3]), DECIMALS["angle"])
    out["tip_mm"] = np.round(e["tip"], DECIMALS["length"])
    out["alarm"] = e["alarm"].astype(int)
    names = np.array(
        ["ok" if s == 0 else ";".join(f for b, f in enumerate(FLAG_NAMES) if s >> b & 1) for s in range(16)],
        dtype=object,
    )
    out["status"] = names[e["status"]]
    return pd.DataFrame(out)


# --check: each column's largest tolerated |otosense - numpy|. otosense
# computes in f32 from readings rounded to f32 and writes a fixed number of
# decimals; the peer computes in f64. Both effects are below one unit of
# the last decimal written; the tolerance is five such units.
TOLERANCES = {"force": 5e-3, "torque": 5e-4, "length": 5e-5, "angle": 5e-4}
KIND = {"fx_mn": "force", "fy_mn": "force", "tx_nmm": "torque", "ty_nmm": "torque", "dx_mm": "length",
        "dy_mm": "length", "thx_deg": "angle", "thy_deg": "angle", "tip_mm": "length"}
# A contact within this much of its threshold, or a tip within this much of
# the admissible radius, may fall either way in f32.
BORDER_MN = 0.01
BORDER_MM = 1e-4


def check(path, ours, e, n):
    """Compares otosense's estimates at `path` with ours; True if they agree."""
    theirs = pd.read_csv(path)
    if len(theirs) != len(ours):
        print(f"check: {path} has {len(theirs)} rows, the peer {len(ours)}")
        return False
    agree = True
    kinds = dict(KIND, **{f"f{i + 1}_mn": "force" for i in range(n)})
    print(f"check against {path}: {len(ours)} rows")
    print(f"  {'column':<8} {'max |otosense - numpy|':>24} {'tolerance':>10}")
    for name, kind in kinds.items():
        a, b = theirs[name].to_numpy(float), ours[name].to_numpy(float)
        empty = np.isnan(a) != np.isnan(b)
        both = ~np.isnan(a) & ~np.isnan(b)
        worst = np.abs(a[both] - b[both]).max(initial=0.0)
        ok = worst <= TOLERANCES[kind] and not empty.any()
        agree &= ok
        note = "" if ok else f"  DISAGREE ({empty.sum()} empty-cell differences)"
        print(f"  {name:<8} {worst:>24.3g} {TOLERANCES[kind]:>10.0e}{note}")
    near_threshold = (np.abs(e["f_raw"] - e["threshold"]) < BORDER_MN).any(axis=1)
    near_radius = np.abs(e["tip"] - ADMISSIBLE_RADIUS_MM) < BORDER_MM
    contact_cols = [f"c{i + 1}" for i in range(n)]
    differs = {
        "contact": (theirs[contact_cols].fillna(-1).to_numpy() != ours[contact_cols].fillna(-1).to_numpy()).any(axis=1),
        "alarm": theirs["alarm"].to_numpy() != ours["alarm"].to_numpy(),
        "status": theirs["status"].to_numpy() != ours["status"].to_numpy(),
    }
    border = {"contact": near_threshold, "alarm": near_radius | near_threshold, "status": np.zeros(len(ours), bool)}
    for name, d in differs.items():
        real = d & ~border[name]
        agree &= not real.any()
        print(f"  {name:<8} {d.sum()} rows differ, {(d & border[name]).sum()} of them at a threshold")
    print("check: " + ("agrees" if agree else "DISAGREES"))
    return agree


def main():
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--calibration", required=True)
    parser.add_argument("--input", required=True)
    parser.add_argument("-o", "--output", required=True)
    parser.add_argument("--contact-threshold-mn", type=float)
    parser.add_argument("--check", metavar="ESTIMATES", help="otosense's estimates of the same trial")
    args = parser.parse_args()

    started = time.perf_counter()
    with open(args.calibration, "rb") as f:
        cal = tomllib.load(f)
    n = len(cal["actuator"])
    v_cols = [f"v{i + 1}_ul" for i in range(n)]
    p_cols = [f"p{i + 1}_kpa" for i in range(n)]
    trial = pd.read_csv(args.input, usecols=["t_s", *v_cols, *p_cols], dtype=float)
    read = time.perf_counter()
    e = estimate(cal, trial[v_cols].to_numpy(), trial[p_cols].to_numpy(), args.contact_threshold_mn)
    ours = table(trial["t_s"].to_numpy(), e, n)
    computed = time.perf_counter()
    ours.to_csv(args.output, index=False)
    done = time.perf_counter()

    rows = len(ours)
    total = done - started
    print(
        f"numpy_estimate: {rows} rows in {total:.2f} s (read {read - started:.2f} s, "
        f"estimate {computed - read:.2f} s, write {done - computed:.2f} s): {rows / total:.0f} rows/s"
    )
    if args.check and not check(args.check, ours, e, n):
        sys.exit(1)


if __name__ == "__main__":
    main()
