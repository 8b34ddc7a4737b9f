#!/usr/bin/env bash
# The whole test suite. Installs what the tests need first (idempotent).
set -euo pipefail
cd "$(dirname "$0")/.."
cargo test --release --locked --all-targets
