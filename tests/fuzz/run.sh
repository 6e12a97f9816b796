#!/usr/bin/env bash
# The fuzz smoke run: every cargo-fuzz target (fuzz/) for a bounded time
# from its seeds, then every kept crash input (fuzz/regressions/) once.
# Installs cargo-fuzz when missing; needs the nightly toolchain.
#   FUZZ_SECONDS   time per target (default 20; docs/benchmarks.md's figures are 600)
set -euo pipefail
cd "$(dirname "$0")/../../fuzz"
seconds="${FUZZ_SECONDS:-20}"
if ! cargo fuzz --version >/dev/null 2>&1; then
  cargo install --quiet --locked cargo-fuzz --version 0.13.2
fi
cargo +nightly fuzz build -O
work="$(mktemp -d)"
trap 'rm -rf "$work"' EXIT
for target in $(cargo +nightly fuzz list); do
  mkdir -p "$work/$target"
  # New inputs go to the scratch corpus (first directory), seeds stay as committed.
  cargo +nightly fuzz run -O "$target" "$work/$target" "seeds/$target" -- \
    -max_total_time="$seconds" -seed=1 -rss_limit_mb=2048 -max_len=65536 -print_final_stats=1 \
    2>"$work/$target.log" || { tail -40 "$work/$target.log"; echo "fuzz target $target failed"; exit 1; }
  runs="$(grep -o 'stat::number_of_executed_units: *[0-9]*' "$work/$target.log" | grep -o '[0-9]*$')"
  echo "fuzz $target: ${runs:-?} runs in ${seconds} s, 0 crashes"
  kept=()
  if [ -d "regressions/$target" ]; then
    mapfile -t kept < <(find "regressions/$target" -type f ! -name .gitkeep | sort)
  fi
  if [ "${#kept[@]}" -gt 0 ]; then
    cargo +nightly fuzz run -O "$target" "${kept[@]}" -- -runs=1 2>"$work/$target.regressions.log" \
      || { tail -40 "$work/$target.regressions.log"; echo "a kept crash of $target crashes again"; exit 1; }
    echo "fuzz $target: ${#kept[@]} kept crash inputs pass"
  fi
done
