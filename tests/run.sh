#!/usr/bin/env bash
# The whole test suite, from a clean clone. CI runs exactly this.
set -euo pipefail
cd "$(dirname "$0")/.."
cargo test --workspace --locked "$@"
