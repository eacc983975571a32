#!/usr/bin/env bash
# Sets up Groovebench on a fresh Debian 12 machine (as root or with sudo): the system libraries
# the renderers need, then a virtual environment in .venv with the project installed editable.
set -euo pipefail
cd "$(dirname "$0")"

# libllvm19: Mitsuba's LLVM variant crashes with Debian's default LLVM 14/15.
# Mesa's EGL and llvmpipe: headless OpenGL without a GPU.
# chromium: the tests load the HTML report in a headless browser (tests/test_report_browser.py).
packages=(libllvm19 libegl1 libegl-mesa0 libgl1-mesa-dri libgles2 python3-venv chromium)
missing=()
for p in "${packages[@]}"; do
  dpkg-query -W -f='${Status}' "$p" 2>/dev/null | grep -q "install ok installed" || missing+=("$p")
done
if [ ${#missing[@]} -gt 0 ]; then
  echo "setup: installing Debian packages: ${missing[*]}"
  sudo_cmd=""; [ "$(id -u)" -ne 0 ] && sudo_cmd="sudo"
  $sudo_cmd apt-get update -qq
  DEBIAN_FRONTEND=noninteractive $sudo_cmd apt-get install -y -qq "${missing[@]}" >/dev/null
fi

python=${PYTHON:-python3}
if [ ! -x .venv/bin/python ]; then
  echo "setup: creating .venv with $($python --version)"
  "$python" -m venv .venv
fi
.venv/bin/python -m pip install -q --upgrade pip
.venv/bin/python -m pip install -q -e '.[test]'
echo "setup: done (.venv/bin/groovebench, .venv/bin/python -m pytest)"
