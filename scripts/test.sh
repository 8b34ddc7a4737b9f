#!/usr/bin/env bash
# The whole test suite. Installs what the tests need first (idempotent), then runs
# the default build's tests and the `hardware` feature's protocol-level tests.
set -euo pipefail
cd "$(dirname "$0")/.."

echo "== test dependencies: ONNX Runtime (loaded at run time by ort, from the PyPI wheel)"
python3 -m pip install --quiet --disable-pip-version-check onnxruntime==1.31.1

echo "== default build: all tests (unit, integration, benches in test mode), then doctests"
cargo test --release --locked --all-targets
cargo test --release --locked --doc

echo "== feature hardware: build, and the tests against the fake robot and fake hand"
cargo build --release --locked --features hardware
cargo test --release --locked --features hardware --lib \
    --test franka_fake --test qb_softhand_pty --test config_hardware --test cli_daemon
