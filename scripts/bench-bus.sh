#!/usr/bin/env bash
# Bus benchmarks (figures for README, not tests):
#   1. lockstep cycles/s of the shared-memory bus itself (`amb bus bench`);
#   2. lockstep cycles/s of the whole co-simulation over shared memory (`amb plant` +
#      `amb controller`, the short expander scenario) against the same run in one
#      process (`amb sim --closed-loop`);
#   3. real time over shared memory: the plant paced at the 10 kHz loop rate, the
#      sample → command latency (plant sends sample k → command k received), against
#      cyclictest at the same rate in the same run (right after, same machine state);
#   4. the same real-time run with the drop recorder on (10 kHz, every cycle recorded,
#      a drop 0.15 s in): the latency with and without it.
# The vcan figures come from the guest run (scripts/vcan-tests.sh → bench-vcan.json).
set -euo pipefail
cd "$(dirname "$0")/.."
cargo build --release -q -p amb-tools --bin amb
AMB=target/release/amb
RIG=configs/rigs/expander.toml
cleanup() { rm -rf /dev/shm/iox2_* /tmp/iceoryx2 2>/dev/null || true; }
trap cleanup EXIT

echo "== 1. shared-memory bus, lockstep round trips"
$AMB bus bench --bus shm:bench-$$ --cycles 300000

echo "== 2. co-simulation in lockstep: one process vs plant + controller on shm"
SC=tests/fixtures/expander-bus-short.toml
$AMB sim $RIG --closed-loop --scenario $SC --out /tmp/amb-bench-inproc.mcap | grep -E "wall time|frame digest"
$AMB controller $RIG --bus shm:co-$$ --scenario $SC --json > /tmp/amb-bench-ctrl.json &
$AMB plant $RIG --bus shm:co-$$ --scenario $SC --json > /tmp/amb-bench-plant.json
wait
python3 - <<'PY'
import json
p = json.load(open("/tmp/amb-bench-plant.json"))
print(f"bus: {p['cycles']} cycles in {p['wall_s']:.3f} s = {p['cycles']/p['wall_s']:.0f} cycles/s, digest {p['digest']}")
PY

echo "== 3. real time on shm: sample -> command latency vs cyclictest (10 kHz)"
HOLD=tests/fixtures/expander-bus-levitate.toml
$AMB controller $RIG --bus shm:rt-$$ --scenario $HOLD --json > /tmp/amb-bench-rtc.json &
$AMB plant $RIG --bus shm:rt-$$ --scenario $HOLD --clock realtime --duration 5 --json > /tmp/amb-bench-rtp.json
wait
if ! command -v cyclictest >/dev/null 2>&1; then
  apt-get install -y -q rt-tests >/dev/null 2>&1 || true
fi
CYC=""
if command -v cyclictest >/dev/null 2>&1; then
  CYC=$(cyclictest -t1 -p80 -i100 -l50000 -q -h2000 2>/dev/null || true)
fi
CYC="$CYC" python3 - <<'PY'
import json, os
p = json.load(open("/tmp/amb-bench-rtp.json"))
lat = p["latency_ns"]
print(f"real-time plant: {p['cycles']} cycles, {p['missed_commands']} without a fresh command, "
      f"latency p50 {lat[0]/1e3:.1f} µs, p99 {lat[1]/1e3:.1f} µs, max {lat[2]/1e3:.1f} µs")
h = {}
for line in os.environ.get("CYC", "").splitlines():
    parts = line.split()
    if len(parts) == 2 and parts[0].isdigit() and parts[1].isdigit():
        h[int(parts[0])] = int(parts[1])
n = sum(h.values())
if n:
    def q(f):
        acc = 0
        for us in sorted(h):
            acc += h[us]
            if acc >= f * n:
                return us
    c50, c99 = q(0.5), q(0.99)
    print(f"cyclictest 10 kHz SCHED_FIFO: p50 {c50} µs, p99 {c99} µs ({n} samples)")
    print(f"ratio latency / cyclictest wake-up: p50 {lat[0]/1e3/max(c50,1):.2f}, p99 {lat[1]/1e3/max(c99,1):.2f}")
else:
    print("cyclictest not available: no comparison")
PY

echo "== 4. real time with the drop recorder on (every cycle at 10 kHz)"
DROP=tests/fixtures/expander-bus-drop-hold.toml
REC=$(mktemp -d)
$AMB controller $RIG --bus shm:rr-$$ --scenario $DROP --record "$REC" --record-rate 10000 --json > /tmp/amb-bench-rrc.json &
$AMB plant $RIG --bus shm:rr-$$ --scenario $DROP --clock realtime --duration 5 --json > /tmp/amb-bench-rrp.json
wait
$AMB controller $RIG --bus shm:rn-$$ --scenario $DROP --json > /tmp/amb-bench-rnc.json &
$AMB plant $RIG --bus shm:rn-$$ --scenario $DROP --clock realtime --duration 5 --json > /tmp/amb-bench-rnp.json
wait
rm -rf "$REC"
python3 - <<'PY'
import json
for name, p, c in [("without recorder", "/tmp/amb-bench-rnp.json", "/tmp/amb-bench-rnc.json"),
                   ("with recorder   ", "/tmp/amb-bench-rrp.json", "/tmp/amb-bench-rrc.json")]:
    p = json.load(open(p)); c = json.load(open(c))
    lat = p["latency_ns"]; comp = c["compute_ns"]
    rec = c.get("recorder") or {}
    extra = ""
    if rec:
        extra = f", {sum(r[2] for r in rec['records'])} samples recorded, {rec['overflows']} overflows"
    print(f"{name}: latency p50 {lat[0]/1e3:.1f} µs, p99 {lat[1]/1e3:.1f} µs; controller step p50 {comp[0]} ns, p99 {comp[1]} ns; "
          f"{p['missed_commands']} cycles without a fresh command{extra}")
PY
