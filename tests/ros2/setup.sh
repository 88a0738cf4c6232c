#!/usr/bin/env bash
# The Python environment of tests/ros2/check_mcap.py: MCAP's own ROS 2
# decoder (mcap-ros2-support, no ROS installation needed) in a venv at $1
# (default: target/ros2-venv), made once. A venv, because a system Python
# may be externally managed (PEP 668). Needs python3 with venv and ensurepip
# (Debian: python3-venv); .ci/run installs them.
set -euo pipefail
venv=${1:-target/ros2-venv}
packages=(mcap==1.6.0 mcap-ros2-support==0.6.0)
if "$venv/bin/python" -c 'import mcap_ros2.decoder, mcap_ros2._dynamic' 2>/dev/null; then
    exit 0
fi
python3 -m venv "$venv"
"$venv/bin/python" -m pip install --quiet --disable-pip-version-check "${packages[@]}"
"$venv/bin/python" -c 'import mcap_ros2.decoder, mcap_ros2._dynamic'
