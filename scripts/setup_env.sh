#!/usr/bin/env bash
# Install what sqam needs on a fresh Debian machine (run as root): Debian packages, then a
# virtual environment in .venv with the package and its test/baseline extras.
# Sourced by scripts/main.sh and scripts/test.sh; safe to run again (it skips what is there).
set -euo pipefail
ROOT="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
DEB_PKGS=(libeigen3-dev doctest-dev cmake g++ ninja-build colcon python3-colcon-cmake python3-colcon-ros python3-venv
          chromium  # chromium: headless browser that the replay tests open replay.html in
          # cross builds of the real-time core (scripts/cross_build.sh, docs/firmware.md)
          gcc-arm-none-eabi libnewlib-arm-none-eabi libstdc++-arm-none-eabi-newlib g++-aarch64-linux-gnu qemu-user)
missing=()
for p in "${DEB_PKGS[@]}"; do dpkg -s "$p" >/dev/null 2>&1 || missing+=("$p"); done
if [ ${#missing[@]} -gt 0 ]; then
  echo "[setup] apt-get install ${missing[*]}"
  export DEBIAN_FRONTEND=noninteractive
  apt-get update -qq
  apt-get install -y -qq "${missing[@]}" >/dev/null
fi
PY="${SQAM_PYTHON:-python3}"
if [ ! -x "$ROOT/.venv/bin/python" ]; then
  echo "[setup] creating $ROOT/.venv"
  "$PY" -m venv "$ROOT/.venv"
fi
VPY="$ROOT/.venv/bin/python"
"$VPY" -m pip install -q --upgrade pip >/dev/null
echo "[setup] pip install $ROOT[${SQAM_EXTRAS:-test,baselines,sweep}]"
"$VPY" -m pip install -q "$ROOT[${SQAM_EXTRAS:-test,baselines,sweep}]"
