#!/usr/bin/env bash
# Installs what the browser tests need (Debian's Chromium, npm's playwright-core)
# and runs them against a freshly built ilc-console.
set -euo pipefail
cd "$(dirname "$0")"
if ! command -v chromium >/dev/null 2>&1; then
  if [ "$(id -u)" = 0 ]; then SUDO=""; else SUDO="sudo"; fi
  $SUDO apt-get update -qq
  DEBIAN_FRONTEND=noninteractive $SUDO apt-get install -y -qq --no-install-recommends chromium >/dev/null
fi
[ -d node_modules/playwright-core ] || npm install --no-audit --no-fund --silent
# tests/run.sh passes the binary `cargo test` built (one build serves both);
# run alone, this builds it.
if [ -z "${ILC_CONSOLE_BIN:-}" ]; then
  (cd ../.. && cargo build --locked --bin ilc-console)
fi
node console.test.mjs
