#!/usr/bin/env bash
# The OpenAPI document as client generators see it: the served document
# validated by openapi-spec-validator, a Python client generated from it by
# openapi-python-client (no edits; any warning about an operation or answer
# it could not parse fails), and that client running a whole session
# (tests/openapi/session.py) against a live server. The tools go into a
# venv (target/openapi-venv), pinned.
set -euo pipefail
cd "$(dirname "$0")/../.."
venv=target/openapi-venv
if [ ! -x "$venv/bin/openapi-python-client" ] || [ ! -x "$venv/bin/ruff" ]; then
  python3 -m venv "$venv"
  "$venv/bin/pip" install --quiet --disable-pip-version-check \
    openapi-python-client==0.29.1 openapi-spec-validator==0.9.0 ruff==0.17.7
fi
bin="${ILC_CONSOLE_BIN:-target/debug/ilc-console}"
[ -x "$bin" ] || cargo build --locked --bin ilc-console
work=$(mktemp -d)
token="openapi-client-test-token"
ILC_OPERATOR_TOKEN="$token" "$bin" serve --bind 127.0.0.1:0 --data-dir "$work/data" --pacing fast \
  > "$work/serve.log" 2>&1 &
server=$!
trap 'kill $server 2>/dev/null || true; wait $server 2>/dev/null || true; rm -rf "$work"' EXIT
base=""
for _ in $(seq 1 600); do
  base=$(sed -n 's#^ILC console listening on \(http://[^/]*\)/$#\1#p' "$work/serve.log")
  [ -n "$base" ] && break
  kill -0 $server 2>/dev/null || { cat "$work/serve.log"; echo "the console did not start"; exit 1; }
  sleep 0.1
done
[ -n "$base" ] || { echo "the console printed no address"; exit 1; }
curl -sf "$base/api/openapi.json" -o "$work/openapi.json"
"$venv/bin/openapi-spec-validator" "$work/openapi.json"
mkdir "$work/client"
tools="$PWD/$venv/bin"
# ruff (the generator's formatter) from the venv too.
( cd "$work/client" && PATH="$tools:$PATH" "$tools/openapi-python-client" generate \
    --path "$work/openapi.json" --meta none ) > "$work/generate.log" 2>&1 || { cat "$work/generate.log"; exit 1; }
if grep -E "Warning|WARNING|Cannot|Unable|not in PATH" "$work/generate.log"; then
  cat "$work/generate.log"
  echo "openapi-python-client could not use all of the document"
  exit 1
fi
PYTHONPATH="$work/client" "$venv/bin/python" tests/openapi/session.py "$base" "$token"
