#!/usr/bin/env bash
# Self-test of scripts/vcan-guest.sh: boots the vcan guest once, sends a classic CAN
# frame and a CAN FD frame on vcan0 while candump records them, and checks on the host
# that both frames came back in out/dump.log, that vcan0 and vcan1 exist with MTU 72,
# that --bin and --file arrive and that the guest script's output reaches guest.log.
# A second, short boot checks that the guest script's exit status is passed through,
# with the results over the serial console (the fallback when the result disk fails).
# With VCAN_SELFTEST_FULL=1 a third boot checks the timeout path (exit 124, partial
# results kept).
#
# Usage: scripts/vcan-guest-selftest.sh          (exit 0 when every check passes)
set -euo pipefail
cd "$(dirname "$0")/.."

HARNESS=scripts/vcan-guest.sh
T=$(mktemp -d "${TMPDIR:-/tmp}/vcan-selftest.XXXXXX")
trap 'rm -rf "$T"' EXIT

pass=0
fail=0
check() { # check DESCRIPTION COMMAND...
  local what=$1; shift
  if "$@"; then echo "ok   $what"; pass=$((pass + 1)); else echo "FAIL $what"; fail=$((fail + 1)); fi
}

# Payload: a --bin (a tiny shell script, so no Rust build is needed) and a --file.
printf '#!/bin/sh\necho "hello from --bin, args: $*"\n' >"$T/vcan-hello"
chmod +x "$T/vcan-hello"
echo "payload-1234" >"$T/data.txt"

# ------------------------------------------------------------------------- main boot
# shellcheck disable=SC2016  # expanded in the guest
GUEST='
set -e
candump -L vcan0 > out/dump.log &
sleep 0.3
cansend vcan0 123#DEADBEEF
cansend vcan0 123##1112233445566778899
sleep 0.3
kill %1
for i in vcan0 vcan1; do
  ip -d link show "$i" > "out/$i.link"
  cat "/sys/class/net/$i/mtu" > "out/$i.mtu"
done
vcan-hello a b > out/hello.txt
cp data.txt out/data-copy.txt
echo "guest says bye"
'
start=$(date +%s.%N)
set +e
"$HARNESS" --out "$T/out" --bin "$T/vcan-hello" --file "$T/data.txt" --timeout 120 -- "$GUEST"
rc=$?
set -e
boot=$(awk -v s="$start" -v e="$(date +%s.%N)" 'BEGIN { printf "%.1f", e - s }')

check "main boot: exit status 0 (got $rc)" test "$rc" -eq 0
check "dump.log: classic frame 123#DEADBEEF on vcan0" \
  grep -qE '^\([0-9.]+\) vcan0 123#DEADBEEF$' "$T/out/dump.log"
# 9 data bytes are not a CAN FD length: the frame is padded to 12 bytes with zeros.
check "dump.log: CAN FD frame 123##1 112233445566778899(000000) on vcan0" \
  grep -qE '^\([0-9.]+\) vcan0 123##[15]112233445566778899(00)*$' "$T/out/dump.log"
check "dump.log: exactly 2 frames" test "$(grep -c vcan0 "$T/out/dump.log" 2>/dev/null)" -eq 2
check "vcan0 exists, MTU 72" grep -qx 72 "$T/out/vcan0.mtu"
check "vcan1 exists, MTU 72" grep -qx 72 "$T/out/vcan1.mtu"
check "vcan1 is a vcan link (iproute2 ip -d)" grep -q 'vcan' "$T/out/vcan1.link"
check "--bin runs in the guest" grep -qx 'hello from --bin, args: a b' "$T/out/hello.txt"
check "--file arrives in /work" grep -qx 'payload-1234' "$T/out/data-copy.txt"
check "guest.log holds the script output" grep -qx 'guest says bye' "$T/out/guest.log"
if [ "$fail" -gt 0 ]; then
  echo "--- dump.log"; cat "$T/out/dump.log" 2>/dev/null || true
  echo "--- console.log (tail)"; tail -n 30 "$T/out/console.log" 2>/dev/null || true
fi

# ------------------------------------------------------------------ exit status boot
set +e
VCAN_GUEST_TRANSPORT=serial VCAN_GUEST_STREAM=0 "$HARNESS" --out "$T/out2" --vcan 0 --timeout 120 -- 'echo partial > out/p.txt; exit 7'
rc=$?
set -e
check "exit status of the guest script is passed through (7, got $rc)" test "$rc" -eq 7
check "results come back (serial console) when the script fails" grep -qx partial "$T/out2/p.txt"

# ---------------------------------------------------------------------- timeout boot
if [ "${VCAN_SELFTEST_FULL:-0}" = 1 ]; then
  set +e
  VCAN_GUEST_STREAM=0 "$HARNESS" --out "$T/out3" --timeout 40 -- 'echo before > out/b.txt; sleep 1000'
  rc=$?
  set -e
  check "timeout: exit status 124 (got $rc)" test "$rc" -eq 124
  check "timeout: partial results kept" grep -qx before "$T/out3/b.txt"
fi

echo "vcan-guest self-test: main boot ${boot} s wall"
echo "$pass passed, $fail failed"
[ "$fail" -eq 0 ]
