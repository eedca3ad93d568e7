#!/usr/bin/env bash
# Debian's ROS1 (ros_comm 1.15) for the tests that talk to a real roscore, and the venv on
# Debian's own Python that runs the robot node there (as a Noetic robot runs it).
#
#   scripts/install-ros1.sh          install what is missing (root only; quick when all is there)
#
# What it sets up:
#   * Debian packages: roscore (ros-core), rospy, dynamic_reconfigure, the message packages;
#   * .venv/ros1/: `python3 -m venv --system-site-packages` on /usr/bin/python3 (so Debian's
#     rospy is importable) with numpy, opencv-python-headless and onnxruntime from pip (Debian
#     ships no onnxruntime, and its numpy/cv2 are older than the venv's): exactly what the node
#     needs on a robot. The node itself runs from a bundle's python/ folder, not from an install.
#
# Not root (a developer's machine): prints what to do and exits 0; the ROS tests then skip.
set -euo pipefail
cd "$(dirname "$0")/.."

PACKAGES=(ros-core python3-rospy python3-rosbag python3-roslaunch python3-dynamic-reconfigure
          ros-std-msgs ros-sensor-msgs ros-geometry-msgs ros-nav-msgs
          python3-std-msgs python3-sensor-msgs python3-geometry-msgs python3-nav-msgs python3-venv)
VENV=.venv/ros1
PIP_PACKAGES=("numpy>=1.24,<3" "opencv-python-headless>=4.6,<6" "onnxruntime>=1.16,<2")

missing=()
for p in "${PACKAGES[@]}"; do
    dpkg -s "$p" >/dev/null 2>&1 || missing+=("$p")
done
if [ ${#missing[@]} -gt 0 ]; then
    if [ "$(id -u)" != 0 ] || ! command -v apt-get >/dev/null; then
        echo "install-ros1: not root or no apt-get: the ROS1 tests will skip" \
             "(as root: apt-get install ${missing[*]})" >&2
        exit 0
    fi
    echo "install-ros1: installing ${missing[*]}" >&2
    export DEBIAN_FRONTEND=noninteractive
    apt-get update -qq
    apt-get install -y -qq --no-install-recommends "${PACKAGES[@]}" >/dev/null
fi

stamp="$VENV/.installed-stamp"
if [ ! -f "$stamp" ] || [ "$0" -nt "$stamp" ]; then
    echo "install-ros1: setting up $VENV on /usr/bin/python3" >&2
    rm -rf "$VENV"
    /usr/bin/python3 -m venv --system-site-packages "$VENV"
    "$VENV/bin/python" -m pip install -q --disable-pip-version-check "${PIP_PACKAGES[@]}"
    "$VENV/bin/python" -c "import rospy, dynamic_reconfigure.client, numpy, cv2, onnxruntime"
    touch "$stamp"
fi
