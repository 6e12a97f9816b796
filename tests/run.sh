#!/usr/bin/env bash
# The whole test suite, from a clean clone. CI runs exactly this.
# 1. every Rust test (unit, integration, sockets, robot-sim process, images);
# 2. the browser tests in headless Chromium (tests/browser/run.sh installs
#    Chromium and playwright-core when they are missing).
set -euo pipefail
cd "$(dirname "$0")/.."
cargo test --workspace --locked "$@"
tests/browser/run.sh
