#!/usr/bin/env bash
# Give a Blender executable's own Python what the studio's plan side needs (numpy<2, pyarrow,
# PyYAML, tqdm), in .blender-deps/, which blender/render_sequences.py puts on sys.path.
# With BLENDER=blender and none on the PATH, installs Debian's blender package first.
set -euo pipefail
cd "$(dirname "$0")/.."
BLENDER=${1:-blender}
TARGET=.blender-deps

if ! command -v "$BLENDER" >/dev/null 2>&1; then
    if [ "$BLENDER" = blender ]; then
        echo "blender-deps: installing Debian's blender package"
        SUDO=""; [ "$(id -u)" -eq 0 ] || SUDO="sudo"
        $SUDO apt-get update -qq
        DEBIAN_FRONTEND=noninteractive $SUDO apt-get install -y -qq --no-install-recommends blender
    else
        echo "blender-deps: no Blender executable at $BLENDER" >&2
        exit 2
    fi
fi

pyver=$("$BLENDER" -b --factory-startup --python-exit-code 1 \
        --python-expr "import sys; print('PYVER=%d.%d' % sys.version_info[:2])" 2>/dev/null |
        sed -n 's/^PYVER=//p')
[ -n "$pyver" ] || { echo "blender-deps: could not ask $BLENDER for its Python version" >&2; exit 2; }

want="$pyver $(grep -E '^(numpy|pyarrow|PyYAML|pyyaml|tqdm)==' constraints.txt | sort | tr '\n' ' ')"
if [ -f "$TARGET/.stamp" ] && [ "$(cat "$TARGET/.stamp")" = "$want" ]; then
    echo "blender-deps: up to date for Blender's Python $pyver"
    exit 0
fi
rm -rf "$TARGET"
# Wheels for Blender's Python version, whatever Python runs pip.
.venv/bin/python -m pip install -q --only-binary=:all: --python-version "$pyver" \
    --target "$TARGET" -c constraints.txt numpy pyarrow pyyaml tqdm
echo "$want" > "$TARGET/.stamp"
echo "blender-deps: installed numpy, pyarrow, pyyaml, tqdm for Blender's Python $pyver in $TARGET"
