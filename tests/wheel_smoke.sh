#!/usr/bin/env bash
# The wheel on a machine without build tools: a fresh virtual environment, the repaired
# manylinux wheel and its runtime dependencies from PyPI, then `lidarmap --version` and
# `lidarmap demo` with a PATH that holds no cmake, no compiler and no make (only the venv's
# bin and links to the few programs Python and pip need), and no source tree on sys.path.
# Usage: tests/wheel_smoke.sh DIST_DIR   (prints the install and demo times)
set -euo pipefail
dist=$(cd "${1:-dist}" && pwd)
wheel=$(ls "$dist"/lidarmap-*manylinux*.whl | tail -1)
work=$(mktemp -d)
trap 'rm -rf "$work"' EXIT
py=$(command -v python3)
"$py" -m venv "$work/venv"
mkdir "$work/tools"
for tool in sh bash env uname ls cat rm mkdir date; do  # what pip and lidarmap may call; no build tools
  p=$(command -v "$tool" || true)
  [ -n "$p" ] && ln -s "$p" "$work/tools/$tool"
done
export PATH="$work/venv/bin:$work/tools"
unset PYTHONPATH
for tool in cmake c++ g++ gcc cc make ninja; do
  if command -v "$tool" >/dev/null 2>&1; then echo "wheel_smoke: $tool is on PATH" >&2; exit 1; fi
done
cd "$work"
t0=$(date +%s.%N)
# --no-compile: byte-compiling SciPy and matplotlib takes minutes of CPU on a small machine;
# the modules lidarmap imports compile on first use.
pip install -q --disable-pip-version-check --no-compile "$wheel"
t1=$(date +%s.%N)
python -c "import lidarmap, sys; assert 'site-packages' in lidarmap.__file__, lidarmap.__file__; print('imported', lidarmap.__file__)"
lidarmap --version
MPLBACKEND=Agg lidarmap demo --scenario thesis-b --out "$work/demo" --no-window
t2=$(date +%s.%N)
test -s "$work/demo/map.pgm" && test -s "$work/demo/trajectory_corrected.tum"
python - "$t0" "$t1" "$t2" <<'PY'
import sys
t0, t1, t2 = map(float, sys.argv[1:])
print(f"wheel_smoke: install {t1 - t0:.1f} s, demo {t2 - t1:.1f} s, total {t2 - t0:.1f} s")
PY
echo "wheel_smoke: 1 passed, 0 failed"
