#!/usr/bin/env bash
# One-command set-up: the Debian libraries bpy loads, then .venv with the pinned, tested set.
# Idempotent: a stamp records the hash of what was installed; a second run only checks it.
set -euo pipefail
cd "$(dirname "$0")/.."

PYTHON=${PYTHON:-python3}
VENV=.venv
STAMP=$VENV/.setup-stamp
# What bpy (and OpenCV headless) dlopen at import and for Workbench's EGL context.
DEBIAN_LIBS=(libx11-6 libxxf86vm1 libxfixes3 libxi6 libxrender1 libxkbcommon0 libsm6 libice6
             libgl1 libegl1 libegl-mesa0 libgl1-mesa-dri libglx-mesa0 libgomp1)

missing=()
for pkg in "${DEBIAN_LIBS[@]}"; do
    dpkg-query -W -f='${Status}' "$pkg" 2>/dev/null | grep -q "ok installed" || missing+=("$pkg")
done
if ((${#missing[@]})); then
    echo "setup: installing Debian libraries: ${missing[*]}"
    SUDO=""; [ "$(id -u)" -eq 0 ] || SUDO="sudo"
    $SUDO apt-get update -qq
    DEBIAN_FRONTEND=noninteractive $SUDO apt-get install -y -qq --no-install-recommends "${missing[@]}"
fi

want=$(cat pyproject.toml setup.py constraints.txt scripts/setup.sh | sha256sum | cut -d' ' -f1)
if [ -f "$STAMP" ] && [ "$(cat "$STAMP")" = "$want" ] && [ -x "$VENV/bin/python" ]; then
    echo "setup: .venv is up to date"
    exit 0
fi

[ -x "$VENV/bin/python" ] || "$PYTHON" -m venv "$VENV"
"$VENV/bin/python" -m pip install -q --upgrade "pip>=24" 2>/dev/null || true
"$VENV/bin/python" -m pip install -q -c constraints.txt -e ".[dev]"
"$VENV/bin/python" -c "import bpy, torch, lightning, pyarrow, numpy; print('setup: bpy', bpy.app.version_string, '| torch', torch.__version__, '| lightning', lightning.__version__, '| numpy', numpy.__version__)"
echo "$want" > "$STAMP"
