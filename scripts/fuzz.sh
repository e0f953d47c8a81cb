#!/usr/bin/env bash
# Fuzz rig-io's decoder, candump parser and codec round trip with cargo-fuzz
# (libFuzzer), SECONDS per target (default 60):
#
#   scripts/fuzz.sh 60
#
# Targets (rig-io/fuzz/fuzz_targets): `record` (arbitrary bytes as a drop record:
# inspect, replay stream, recover return, never panic out), `decode` (arbitrary frames into the decoder of
# both shapes and arbitrary text into the candump parser: no panic, statistics add
# up) and `roundtrip` (arbitrary SensorMsg / CommandMsg values encoded and decoded:
# within half an LSB or saturated). Needs the nightly toolchain; installs cargo-fuzz
# from crates.io when it is missing. The corpus is kept in rig-io/fuzz/corpus (not
# committed); a crash leaves its input in rig-io/fuzz/artifacts/<target>/ and fails.
# Memory limits: the mcap crate (0.26) reserves a string's declared length before it
# checks the bytes are there, so a corrupted record can ask for up to 4 GiB of (never
# touched) memory; libFuzzer's default 2 GiB malloc limit would report that as a crash.
set -euo pipefail
cd "$(dirname "$0")/.."

SECS="${1:-60}"
case "$SECS" in
  ''|*[!0-9]*) echo "usage: scripts/fuzz.sh SECONDS" >&2; exit 2 ;;
esac

# Nightly when the machine has it (AddressSanitizer on); otherwise the stable
# toolchain with RUSTC_BOOTSTRAP=1 for cargo-fuzz's -Z flags and no sanitizer (the
# coverage-guided fuzzing and the panic checks are the same; out-of-bounds reads are
# impossible in safe Rust anyway).
if cargo +nightly --version >/dev/null 2>&1; then
  FUZZ=(cargo +nightly fuzz run)
else
  echo "scripts/fuzz.sh: no nightly toolchain: stable with RUSTC_BOOTSTRAP=1, --sanitizer none"
  export RUSTC_BOOTSTRAP=1
  FUZZ=(cargo fuzz run --sanitizer none)
fi
if ! cargo fuzz --version >/dev/null 2>&1; then
  echo "installing cargo-fuzz"
  cargo install --locked cargo-fuzz
fi

cd rig-io
status=0
summary=()
for target in decode roundtrip record; do
  echo "== cargo fuzz run $target (${SECS} s)"
  log="$(mktemp)"
  if "${FUZZ[@]}" "$target" -- -max_total_time="$SECS" -print_final_stats=1 -rss_limit_mb=8192 -malloc_limit_mb=8192 2>&1 | tee "$log" \
      | grep -E '^#[0-9]+[[:space:]]+(DONE|pulse)|panicked|ERROR|Test unit written|SUMMARY'; then :; fi
  rc="${PIPESTATUS[0]}"
  runs="$(grep -oE '^stat::number_of_executed_units: *[0-9]+' "$log" | grep -oE '[0-9]+$' || true)"
  speed="$(grep -oE '^stat::average_exec_per_sec: *[0-9]+' "$log" | grep -oE '[0-9]+$' || true)"
  rm -f "$log"
  if [ "$rc" -ne 0 ]; then
    summary+=("$target: FAILED (exit $rc) after ${runs:-?} runs; input in rig-io/fuzz/artifacts/$target/")
    status=1
  else
    summary+=("$target: ${runs:-?} runs, ${speed:-?} exec/s, no crash")
  fi
done
echo "== fuzz summary (${SECS} s per target)"
printf '%s\n' "${summary[@]}"
exit "$status"
