#!/bin/sh
# Sets up a fresh machine for MocapSphere: the system libraries OpenGL needs (Mesa EGL/GL for
# headless rendering, Xvfb for windowed tests) and a virtual environment in .venv with the
# project installed in editable mode, with its test and Ray extras. Safe to re-run; it skips what is already there.
set -eu
cd "$(dirname "$0")/.."

need=""
for pkg in libegl1 libgl1 libgl1-mesa-dri xvfb xauth xdotool; do
    dpkg -s "$pkg" >/dev/null 2>&1 || need="$need $pkg"
done
if [ -n "$need" ]; then
    if command -v apt-get >/dev/null 2>&1 && [ "$(id -u)" = 0 ]; then
        echo "bootstrap: installing system packages:$need"
        apt-get update -qq
        DEBIAN_FRONTEND=noninteractive apt-get install -y -qq --no-install-recommends $need >/dev/null
    else
        echo "bootstrap: please install these system packages (as root):$need" >&2
    fi
fi

PYTHON="${PYTHON:-python3}"
if [ ! -x .venv/bin/python ]; then
    "$PYTHON" -m venv .venv
fi
.venv/bin/python -m pip install -q --disable-pip-version-check -e '.[test,ray,video]'
