#!/usr/bin/env bash
# The Python package's tests: a venv at $1 (default target/python-venv)
# with pinned maturin, numpy, pandas, pytest, tqdm and matplotlib, made
# once; the extension built once, in release, with the hidden test hook
# (feature test-hooks) and installed into it; then pytest, comparing with
# the command line at $OTOSENSE_CLI (default: the debug build, brought up
# to date here). Needs python3 with venv and ensurepip (Debian:
# python3-venv); .ci/run installs them.
set -euo pipefail
cd "$(dirname "$0")/../.."
target=${CARGO_TARGET_DIR:-target}
venv=${1:-$target/python-venv}
packages=(maturin==1.10.2 numpy==2.4.6 pandas==3.1.2 pytest==9.2.0 tqdm==4.70.1 matplotlib==3.11.2)
if ! "$venv/bin/python" -c 'import maturin, numpy, pandas, pytest, tqdm, matplotlib' 2>/dev/null; then
    python3 -m venv "$venv"
    "$venv/bin/python" -m pip install --quiet --disable-pip-version-check "${packages[@]}"
fi
wheels="$target/python-wheels"
rm -rf "$wheels"
"$venv/bin/maturin" build --quiet --release --manifest-path python/Cargo.toml \
    --features test-hooks --interpreter "$venv/bin/python" --out "$wheels"
"$venv/bin/python" -m pip install --quiet --disable-pip-version-check --force-reinstall --no-deps "$wheels"/otosense-*.whl
# Built every time (a no-op when fresh): a stale binary would compare the
# package with old code.
if [ -z "${OTOSENSE_CLI:-}" ]; then
    cargo build -q -p host --bin otosense
    export OTOSENSE_CLI=$target/debug/otosense
fi
"$venv/bin/python" -m pytest -q -p no:cacheprovider python/tests "${@:2}"
