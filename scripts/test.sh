#!/usr/bin/env bash
# The whole test suite. Installs what the tests need first (idempotent), then runs
# the default build's tests and the `hardware` feature's protocol-level tests.
set -euo pipefail
cd "$(dirname "$0")/.."

echo "== test dependencies: ONNX Runtime (loaded at run time by ort, from the PyPI wheel)"
python3 -m pip install --quiet --disable-pip-version-check onnxruntime==1.31.1
echo "== test dependencies: the MCAP reader (tests/record.rs reads recordings back with it)"
python3 -m pip install --quiet --disable-pip-version-check mcap==1.6.0

echo "== default build: all tests (unit, integration, benches in test mode), then doctests"
cargo test --release --locked --all-targets
cargo test --release --locked --doc

# The `v4l` crate (V4L2 cameras, feature `hardware`) runs bindgen at build time: libclang.
if ! dpkg -s libclang-dev >/dev/null 2>&1; then
    echo "== system package: libclang-dev (bindgen of the v4l crate, feature hardware)"
    as_root=""; [ "$(id -u)" -eq 0 ] || as_root="sudo"
    $as_root apt-get update -qq
    $as_root apt-get install -y --no-install-recommends libclang-dev
fi

echo "== feature hardware: build, and the tests against the fake robot and fake hand"
cargo build --release --locked --features hardware
cargo test --release --locked --features hardware --lib \
    --test franka_fake --test franka_hand_fake --test qb_softhand_pty --test config_hardware \
    --test cli_daemon --test v4l2_backend --test doctor
