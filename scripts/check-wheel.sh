#!/usr/bin/env bash
# Build the wheel as a user's `pip install` would get it (`maturin build --release`), install it
# with plain pip into a fresh virtual environment outside the source tree, and run the README's
# main command there (`tg1d demo --json`): the wheel works without the source tree, on the CPU
# feature level it detects (docs/performance.md, "CPU feature levels"; `TG1D_CPU=baseline` in
# the environment runs the baseline level instead).
# Usage: bash scripts/check-wheel.sh [PYTHON]     (PYTHON: the interpreter, default python3)
set -euo pipefail
cd "$(dirname "$0")/.."
root=$(pwd)
python=${1:-python3}
tmp=$(mktemp -d)
trap 'rm -rf "$tmp"' EXIT

echo "== build the wheel (maturin build --release) into $tmp/wheels"
"$python" -m venv "$tmp/build-venv"
"$tmp/build-venv/bin/python" -m pip install --quiet "maturin>=1.9.4,<2.0"
"$tmp/build-venv/bin/maturin" build --release --quiet --out "$tmp/wheels" -m "$root/crates/tg1d-py/Cargo.toml"
wheel=$(ls "$tmp"/wheels/tg1d-*.whl)
echo "   $(basename "$wheel") ($(du -k "$wheel" | cut -f1) KiB)"

echo "== install it with plain pip into a fresh virtual environment"
"$python" -m venv "$tmp/venv"
"$tmp/venv/bin/python" -m pip install --quiet "$wheel"

echo "== run it outside the source tree"
mkdir "$tmp/run"
cd "$tmp/run"
"$tmp/venv/bin/python" -c "import tg1d; print('tg1d', tg1d.__version__, 'CPU level', tg1d.cpu_level())"
"$tmp/venv/bin/tg1d" demo --json --no-figures > "$tmp/run/demo.json"
"$tmp/venv/bin/python" - "$tmp/run/demo.json" <<'EOF'
import json, sys
with open(sys.argv[1]) as f:
    d = json.load(f)
assert d, "empty demo output"
print("demo: JSON with keys", sorted(d)[:6])
EOF
echo "== the wheel works"
