#!/usr/bin/env bash
# Every test of tg1d: the Rust workspace (core unit tests, integration tests in tests/) and the
# Python package (built from source into a fresh virtual environment, with its test extras).
# Usage: bash scripts/test-all.sh        (from anywhere; CI runs exactly this)
set -euo pipefail
cd "$(dirname "$0")/.."
root=$(pwd)
export CARGO_TERM_COLOR=never

echo "== Rust: lint gates (cargo fmt --check, cargo clippy -D warnings)"
cargo fmt --all --check
cargo clippy --workspace --all-targets --quiet -- -D warnings

echo "== Rust: cargo test (workspace, optimized test profile)"
cargo test --workspace

echo "== Python: build tg1d and install it with its test dependencies"
venv="$root/.venv-test"
if [ ! -x "$venv/bin/python" ]; then
    python3 -m venv "$venv"
fi
"$venv/bin/python" -m pip install --quiet --upgrade pip
# a regular (non-editable) install: the tests import the installed wheel, not the source tree
"$venv/bin/python" -m pip install --quiet "$root[test]"

echo "== Python: the stubs against the built module (mypy stubtest)"
(cd "$root/python/tests" && "$venv/bin/python" -m mypy.stubtest tg1d._tg1d)

echo "== Python: pytest"
cd "$root/python/tests"
"$venv/bin/python" -m pytest -q -p no:cacheprovider "$root/python/tests"
