#!/usr/bin/env bash
# The bus on real SocketCAN: boots a QEMU guest with vcan (scripts/vcan-guest.sh; the
# host kernel has no CAN) and runs there, with statically linked binaries:
#   1. `amb plant` + `amb controller` in lockstep on vcan0+vcan1 with the short
#      expander scenario, candump -L logging both channels, and the in-process loop of
#      the same binary on the same machine (the host then checks that the frame digests
#      agree, and decodes the candump logs with Python cantools against
#      configs/can/amb-hil.dbc);
#   2. the lockstep bus tests of tools/tests/bus_processes.rs on vcan0+vcan1, and the
#      controller loop's no-allocation test and the tokio async receiver on SocketCAN;
#   3. candump/canplayer interop both ways: `amb bus play` of a candump log captured by
#      candump, and canplayer of the same log captured by `amb bus dump`;
#   4. `amb bus bench` on vcan0 (lockstep cycles per second; a benchmark, not a test);
#   5. a two-run campaign (tests/fixtures/campaign-vcan.toml) with `--bus vcan0,vcan1`;
#   6. `amb bus check` of vcan0+vcan1 (up), then with vcan1 down (and the controller's
#      start check refusing it);
#   7. bus faults written as error frames with cansend (vcan passes CAN_ERR_FLAG frames
#      from userspace to every socket with an error filter): error-passive for 0.5 s,
#      back to error-active, bus-off, restarted; the levitated controller's reaction,
#      its lines and its drop record;
#   8. a flooded transmit queue: vcan1 made a 100 kbit/s bus (tc tbf) that the
#      command stream overflows, while the plant runs in real time and the controller
#      answers every sample; the controller counts its TX-queue-full writes;
#   9. the expander on a vendor's own layout (configs/can/mappings/expander-acme.toml):
#      plant and controller levitate and drop it in lockstep, `amb bus dump` logs the
#      frames (the host decodes them with cantools and the vendor's DBC).
# Steps 7-9 run in a second guest (results in OUT/faults). Results land in OUT
# (default target/vcan-out); tools/tests/vcan_guest.rs asserts on
# them. On a host whose kernel has vcan, run the same tests natively instead:
#   sudo modprobe vcan; sudo ip link add vcan0 type vcan; sudo ip link add vcan1 type vcan
#   sudo ip link set vcan0 up; sudo ip link set vcan1 up
#   AMB_TEST_CAN=vcan0+vcan1 cargo test --release -p amb-tools --test bus_processes -- --test-threads 1
set -euo pipefail
cd "$(dirname "$0")/.."
OUT=${1:-target/vcan-out}
TRIPLE=x86_64-unknown-linux-gnu
export CARGO_TARGET_DIR=${CARGO_TARGET_DIR_STATIC:-target/static}
export RUSTFLAGS='-C target-feature=+crt-static'
# Without the `plots` feature: its font libraries (fontconfig, freetype) do not link
# statically, and the guest draws no plots.
cargo build --release --target $TRIPLE -p amb-tools --no-default-features --bin amb
testbin() {  # PACKAGE TEST
  local nf=""
  [ "$1" = amb-tools ] && nf=--no-default-features
  cargo test --release --target $TRIPLE -p "$1" $nf --test "$2" --no-run --message-format=json 2>/dev/null |
    python3 -c 'import sys, json
for l in sys.stdin:
    m = json.loads(l)
    if m.get("reason") == "compiler-artifact" and m.get("executable") and m["target"]["name"] == sys.argv[1]:
        print(m["executable"])' "$2"
}
TESTBIN=$(testbin amb-tools bus_processes)
NOALLOC=$(testbin amb-tools controller_node_no_alloc)
ASYNC=$(testbin rig-io async_bus)
unset RUSTFLAGS CARGO_TARGET_DIR
AMB=target/static/$TRIPLE/release/amb
rm -rf "$OUT"; mkdir -p "$OUT"
STAGE=$(mktemp -d)
trap 'rm -rf "$STAGE"' EXIT
mkdir -p "$STAGE/tests"
cp -r configs "$STAGE/configs"
cp -r tests/fixtures "$STAGE/tests/fixtures"
cp "$TESTBIN" "$STAGE/bus_processes"
cp "$NOALLOC" "$STAGE/controller_node_no_alloc"
cp "$ASYNC" "$STAGE/async_bus"
# The first guest takes 300-380 s here (QEMU TCG emulates the floating point of the
# plant: its physics runs 20-50x slower than on the host, and the host speed itself
# varies 2x within a day); its deadline is 900 s so that a CI machine twice as slow
# still passes. A hang is still cut off there (and by the CI limit).
scripts/vcan-guest.sh --out "$OUT" --timeout "${VCAN_TIMEOUT:-900}" --bin "$AMB" --bin "$STAGE/bus_processes" --bin "$STAGE/controller_node_no_alloc" \
  --bin "$STAGE/async_bus" \
  --file "$STAGE/configs" --file "$STAGE/tests" -- '
export AMB_ROOT=/work AMB_BIN=/bin/amb
SC=tests/fixtures/expander-bus-short.toml
RIG=configs/rigs/expander.toml
candump -L vcan0 > out/candump-vcan0.log & CD0=$!
candump -L vcan1 > out/candump-vcan1.log & CD1=$!
sleep 0.5
amb controller $RIG --bus vcan0+vcan1 --scenario $SC --json > out/ctrl.json 2> out/ctrl.err & CT=$!
amb plant $RIG --bus vcan0+vcan1 --scenario $SC --json > out/plant.json 2> out/plant.err
wait $CT
sleep 0.5
kill $CD0 $CD1
# The in-process loop on this machine (libm may differ between CPUs, so compare here).
amb sim $RIG --closed-loop --scenario $SC --out /tmp/inproc.mcap | sed -n "s/^frame digest //p" > out/guest-digest.txt
echo "digest run done"
AMB_TEST_CAN=vcan0+vcan1 bus_processes --test-threads 1 lockstep levitation corrupted burst > out/tests.txt 2>&1
echo "tests rc=$?" >> out/tests.txt
AMB_TEST_CAN=vcan0+vcan1 controller_node_no_alloc > out/no-alloc.txt 2>&1
echo "no-alloc rc=$?" >> out/no-alloc.txt
AMB_TEST_CAN=vcan0+vcan1 async_bus > out/async.txt 2>&1
echo "async rc=$?" >> out/async.txt
# candump/canplayer interop
head -n 3000 out/candump-vcan0.log > out/short.log
candump -L vcan1 > out/played-by-amb.log & P=$!
sleep 0.5
amb bus play out/short.log --bus vcan1 --rate 1
sleep 0.5
kill $P
amb bus dump --bus vcan1 --count 3000 --duration 60 --out out/dumped-by-amb.log & D=$!
sleep 0.5
canplayer -I out/short.log vcan1=vcan0
wait $D
amb bus bench --bus vcan0 --cycles 30000 --json > out/bench-vcan.json
# A campaign on SocketCAN, two runs at once (one on vcan0, one on vcan1; plant and
# controller processes), and the same campaign in-process on this machine. Its two runs
# are the nominal set of the quickstart, 0.5 s after the drop (not 2.5 s): the full
# quickstart took 210 s of the 552 s deadline of this guest here, and overran it on a
# slower CI machine. (No apostrophes in this script: it is one single-quoted string.)
amb campaign tests/fixtures/campaign-vcan.toml --out /tmp/camp-vcan --bus vcan0,vcan1 --jobs 2 --json > out/campaign-vcan.json 2> out/campaign-vcan.err
echo "campaign rc=$?" >> out/campaign-vcan.err
cp /tmp/camp-vcan/runs/nominal-3000rpm/plant.json out/campaign-vcan-plant.json
amb campaign tests/fixtures/campaign-vcan.toml --out /tmp/camp-inproc --jobs 2 --json > out/campaign-inproc.json 2> out/campaign-inproc.err
for r in /tmp/camp-vcan/runs/*/plant.json; do
  id=$(basename $(dirname $r))
  echo "$id $(grep -o "\"digest\": \"[0-9a-f]*\"" $r | cut -d\" -f4) $(grep -o "\"digest\": \"[0-9a-f]*\"" /tmp/camp-inproc/runs/$id/plant.json | cut -d\" -f4)" >> out/campaign-digests.txt
done
# amb bus check on vcan: what the interfaces are, and a downed one refused.
amb bus check --bus vcan0+vcan1 $RIG --json > out/bus-check.json 2> out/bus-check.err
echo "rc=$?" >> out/bus-check.err
ip -details -statistics -json link show dev vcan0 > out/ip-vcan0.json
ip link set vcan1 down
amb bus check --bus vcan0+vcan1 $RIG --json > out/bus-check-down.json 2> out/bus-check-down.err
echo "rc=$?" >> out/bus-check-down.err
amb controller $RIG --bus vcan0+vcan1 --wait-rig 1 > out/ctrl-down.json 2> out/ctrl-down.err
echo "rc=$?" >> out/ctrl-down.err
ip link set vcan1 up
echo guest done
'
# Steps 7-9 in a guest of their own (its own deadline; results in OUT/faults).
scripts/vcan-guest.sh --out "$OUT/faults" --timeout "${VCAN_TIMEOUT:-600}" --bin "$AMB" \
  --file "$STAGE/configs" --file "$STAGE/tests" -- '
export AMB_ROOT=/work AMB_BIN=/bin/amb
RIG=configs/rigs/expander.toml
# 7. Bus faults as error frames (linux/can/error.h): class CRTL|CNT 0x20000204 with
#    TX passive (data[1] 0x20) and TX errors 130 (data[6] 0x82); the same class with
#    error-active (0x40) and counters 0; BUSOFF 0x20000040; RESTARTED|CRTL|CNT.
cat > /tmp/hold-long.toml <<EOF
[scenario]
name = "hold-long"
rig = "expander"
duration_s = 600.0
seed = 5
on_refusal = "stop"
[initial]
position_m = [0.0, -0.09e-3]
[[steps]]
at = { time_s = 0.05 }
do = "arm"
[[steps]]
do = "levitate"
EOF
amb controller $RIG --bus vcan0+vcan1 --scenario /tmp/hold-long.toml --record /tmp/rec-fault --record-length 2 --pretrigger 0.5 --record-lossless --json > out/fault-ctrl.json 2> out/fault-ctrl.err & CT=$!
amb plant $RIG --bus vcan0+vcan1 --scenario /tmp/hold-long.toml --json > out/fault-plant.json 2> out/fault-plant.err & PL=$!
sleep 4
cansend vcan0 20000204#0020000000008200
sleep 0.5
cansend vcan0 20000204#0040000000000000
sleep 0.5
cansend vcan0 20000040#0000000000000000
sleep 0.5
cansend vcan0 20000304#0040000000000000
sleep 2
kill -TERM $CT; wait $CT || true
kill -TERM $PL; wait $PL || true
mkdir -p out/rec-fault; cp /tmp/rec-fault/*.mcap out/rec-fault/ 2>/dev/null || true
echo "fault run done"
# 8. A flooded transmit queue: vcan1 made a 100 kbit/s bus (tbf) that the
#    command stream (72-byte CAN FD frames at the loop rate) overflows.
/bin/tc qdisc add dev vcan1 root tbf rate 100kbit burst 2kb latency 2ms
amb controller $RIG --bus vcan0+vcan1 --scenario /tmp/hold-long.toml --no-bus-check --json > out/flood-ctrl.json 2> out/flood-ctrl.err & CT=$!
amb plant $RIG --bus vcan0+vcan1 --clock realtime --scenario /tmp/hold-long.toml --duration 0.5 --json > out/flood-plant.json 2> out/flood-plant.err
sleep 1
kill -TERM $CT; wait $CT || true
/bin/tc -s qdisc show dev vcan1 > out/flood-tc.txt 2>&1
/bin/tc qdisc del dev vcan1 root
echo "flood run done"
# 9. The expander on the vendor layout of configs/can/mappings/expander-acme.toml.
cp $RIG configs/rigs/expander-mapped.toml
echo "" >> configs/rigs/expander-mapped.toml
echo "[bus]" >> configs/rigs/expander-mapped.toml
echo "mapping = \"../can/mappings/expander-acme.toml\"" >> configs/rigs/expander-mapped.toml
echo "amp_status_every = 20" >> configs/rigs/expander-mapped.toml
cat > /tmp/mapped-drop.toml <<EOF
[scenario]
name = "mapped-drop"
rig = "expander"
duration_s = 3.0
seed = 3
on_refusal = "stop"
[initial]
position_m = [0.0, -0.09e-3]
[[steps]]
at = { time_s = 0.05 }
do = "arm"
[[steps]]
do = "levitate"
[[steps]]
at = { state = "levitated", after_s = 0.3 }
do = "drop"
pattern = { kind = "all-axes" }
[[steps]]
at = { state = "landed", after_s = 0.1 }
do = "end"
EOF
amb bus dump --bus vcan0+vcan1 --duration 120 --out out/mapped-dump.log 2> out/mapped-dump.err & D=$!
sleep 0.5
MRIG=configs/rigs/expander-mapped.toml
amb controller $MRIG --bus vcan0+vcan1 --scenario /tmp/mapped-drop.toml --json > out/mapped-ctrl.json 2> out/mapped-ctrl.err & CT=$!
amb plant $MRIG --bus vcan0+vcan1 --scenario /tmp/mapped-drop.toml --json > out/mapped-plant.json 2> out/mapped-plant.err
wait $CT || true
sleep 0.5
kill -INT $D; wait $D || true
echo "mapped run done"
echo guest done
'
