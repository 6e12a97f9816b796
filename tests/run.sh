#!/usr/bin/env bash
# The whole test suite, from a clean clone. CI runs exactly this.
# 1. Python's `mcap` reader and Eclipse Cyclone DDS in a venv
#    (target/test-venv): the crash tests check that a recovered recording
#    opens in it; the ROS 2 tests drive a fake ros2_control robot on Cyclone
#    DDS (loopback only);
# 2. every Rust test (unit, integration, sockets, child processes killed
#    and signalled, robot-sim process, images), then the timed connection
#    flood test alone;
# 3. the browser tests in headless Chromium (tests/browser/run.sh installs
#    Chromium and playwright-core when they are missing);
# 4. schemathesis against a live server: every check, the stateful phase,
#    a fixed seed (tests/schemathesis/run.sh installs it in a venv);
# 5. the OpenAPI document as client generators see it: validated, a Python
#    client generated from it, and that client running a whole session
#    (tests/openapi/run.sh installs the tools in a venv);
# 6. the fuzz smoke run: every cargo-fuzz target for 20 s and every kept
#    crash input (tests/fuzz/run.sh installs cargo-fuzz when missing).
set -euo pipefail
cd "$(dirname "$0")/.."
if [ ! -x target/test-venv/bin/python ] || ! target/test-venv/bin/python -c "import mcap, cyclonedds.domain" 2>/dev/null; then
  python3 -m venv target/test-venv
  target/test-venv/bin/pip install --quiet --disable-pip-version-check mcap==1.6.0 cyclonedds==11.0.1
fi
export ILC_TEST_PYTHON="$PWD/target/test-venv/bin/python"
export ILC_REQUIRE_PYTHON_MCAP=1
export ILC_REQUIRE_CYCLONEDDS=1
cargo test --workspace --locked "$@"
# The timed flood test, alone: its stops must answer within 50 ms, measured
# without the rest of the suite competing for the two cores.
cargo test --locked --test integration -- --ignored --test-threads=1
# The binary the integration tests just used: no second build.
export ILC_CONSOLE_BIN="$PWD/target/debug/ilc-console"
tests/browser/run.sh
tests/schemathesis/run.sh
tests/openapi/run.sh
tests/fuzz/run.sh
