#!/usr/bin/env bash
# schemathesis against a live `ilc-console serve` on loopback: every check
# (`--checks all`), every phase including the stateful one, a fixed seed and
# a bounded number of examples per operation. Any failure or 5xx fails it.
# Installs schemathesis in a venv (target/schemathesis-venv) when missing.
#   ILC_CONSOLE_BIN   the binary to serve (default target/debug/ilc-console)
#   ST_EXAMPLES       examples per operation (default 25)
#   ST_CONFIG         the allowances file (default tests/schemathesis/schemathesis.toml;
#                     empty: none, to see what only the schema allows)
set -euo pipefail
cd "$(dirname "$0")/../.."
venv=target/schemathesis-venv
if [ ! -x "$venv/bin/schemathesis" ]; then
  python3 -m venv "$venv"
  "$venv/bin/pip" install --quiet --disable-pip-version-check schemathesis==4.32.5
fi
bin="${ILC_CONSOLE_BIN:-target/debug/ilc-console}"
work="$(mktemp -d)"
port=$((20000 + RANDOM % 20000))
operator="schemathesis-operator-$RANDOM$RANDOM$RANDOM"
ILC_OPERATOR_TOKEN="$operator" ILC_VIEWER_TOKEN="schemathesis-viewer-$RANDOM$RANDOM$RANDOM" \
  "$bin" serve --bind "127.0.0.1:$port" --data-dir "$work/data" --pacing fast >"$work/server.log" 2>&1 &
server=$!
trap 'kill "$server" 2>/dev/null || true; wait "$server" 2>/dev/null || true; rm -rf "$work"' EXIT
# Wait on the condition, with a deadline.
for _ in $(seq 1 100); do
  if curl -sf "http://127.0.0.1:$port/api/openapi.json" >/dev/null; then break; fi
  kill -0 "$server" 2>/dev/null || { cat "$work/server.log"; echo "the server died"; exit 1; }
  sleep 0.1
done
status=0
config="${ST_CONFIG-tests/schemathesis/schemathesis.toml}"
# The allowed refusals are checked by what they say, too (hooks.py).
export PYTHONPATH="$PWD/tests/schemathesis${PYTHONPATH:+:$PYTHONPATH}" SCHEMATHESIS_HOOKS=hooks
"$venv/bin/schemathesis" ${config:+--config-file "$config"} run \
  "http://127.0.0.1:$port/api/openapi.json" \
  -H "Authorization: Bearer $operator" \
  --checks all --phases examples,coverage,fuzzing,stateful \
  --seed 20261214 --max-examples "${ST_EXAMPLES:-25}" \
  --request-timeout 30 --no-color >"$work/schemathesis.txt" 2>&1 || status=$?
tail -25 "$work/schemathesis.txt"
if [ "$status" -ne 0 ]; then
  grep -E "^_+ |^- |Received|curl" "$work/schemathesis.txt" | head -60
  echo "schemathesis failed (exit $status)"
  exit 1
fi
# Belt and braces: the server logged no internal error either.
if grep -q "request failed inside the console" "$work/server.log"; then
  grep "request failed inside the console" "$work/server.log" | head
  echo "the server answered 5xx"
  exit 1
fi
kill -0 "$server" 2>/dev/null || { echo "the server died during the run"; exit 1; }
echo "schemathesis: 0 failures, 0 server errors"
