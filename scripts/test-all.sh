#!/usr/bin/env bash
# Run every test of amb-hil on a Debian machine with the Rust toolchain.
# Installs what the tests need when it is missing: Debian packages (apt-get update
# first) and the Python peers used by the interop tests (mcap, cantools, python-can).
set -euo pipefail
cd "$(dirname "$0")/.."

SUDO=""
if [ "$(id -u)" -ne 0 ] && command -v sudo >/dev/null 2>&1; then SUDO="sudo"; fi

# Debian packages: python3 and pip for the peer checks, a C compiler for zstd-sys,
# fontconfig headers (with pkg-config) to build plotters' TrueType text and a
# sans-serif font for the plot tests to draw with, tmux for the console test and chromium
# for the report test (headless), and Slurm (controller, node daemon, clients, munge
# authentication) for the single-node cluster the Slurm tests start (tools/tests/support/slurm.rs).
APT_PACKAGES=(python3 python3-pip gcc libfontconfig1-dev fonts-dejavu-core tmux chromium
  slurmctld slurmd slurm-client munge)
missing=()
for p in "${APT_PACKAGES[@]}"; do
  dpkg -s "$p" >/dev/null 2>&1 || missing+=("$p")
done
# A python3 or gcc that is not from Debian (pyenv, rustup images) counts as present.
if [ ${#missing[@]} -gt 0 ]; then
  still=()
  for p in "${missing[@]}"; do
    case "$p" in
      python3) command -v python3 >/dev/null 2>&1 || still+=("$p") ;;
      python3-pip) python3 -m pip --version >/dev/null 2>&1 || still+=("$p") ;;
      gcc) command -v cc >/dev/null 2>&1 || still+=("$p") ;;
      *) still+=("$p") ;;
    esac
  done
  missing=("${still[@]+"${still[@]}"}")
fi
if [ ${#missing[@]} -gt 0 ]; then
  echo "installing Debian packages: ${missing[*]}"
  export DEBIAN_FRONTEND=noninteractive
  # A machine whose earlier install was cut off ("dpkg was interrupted") refuses every
  # install until the half-installed packages are configured: finish them first.
  if [ -n "$($SUDO dpkg --audit 2>/dev/null || true)" ]; then
    echo "dpkg reports an interrupted install: dpkg --configure -a, apt-get -f install"
    $SUDO dpkg --configure -a
    $SUDO apt-get install -y -f
  fi
  $SUDO apt-get update
  if ! $SUDO apt-get install -y --no-install-recommends "${missing[@]}"; then
    echo "apt-get install failed; repairing dpkg and retrying once"
    $SUDO dpkg --configure -a || true
    $SUDO apt-get install -y -f || true
    $SUDO apt-get install -y --no-install-recommends "${missing[@]}"
  fi
fi

if ! python3 -c "import mcap, mcap_protobuf, cantools, can" >/dev/null 2>&1; then
  echo "installing Python peers: mcap mcap-protobuf-support cantools python-can"
  python3 -m pip install --quiet mcap mcap-protobuf-support cantools python-can 2>/dev/null \
    || python3 -m pip install --quiet --break-system-packages mcap mcap-protobuf-support cantools python-can
fi

for comp in rustfmt clippy; do
  if ! cargo "${comp/rustfmt/fmt}" --version >/dev/null 2>&1; then
    rustup component add "$comp"
  fi
done

# iceoryx2 (the shared-memory bus) keeps its state in /dev/shm/iox2_* and
# /tmp/iceoryx2; remove what the tests leave there, also when a test fails.
clean_shm() { rm -rf /dev/shm/iox2_* /tmp/iceoryx2 2>/dev/null || true; }
trap clean_shm EXIT

echo "== cargo fmt --check"
cargo fmt --all -- --check
echo "== cargo clippy -D warnings"
cargo clippy --workspace --all-targets --release -- -D warnings
(cd rig-io/fuzz && cargo clippy --release -- -D warnings)
echo "== vcan in a QEMU guest (the host kernel has no CAN): scripts/vcan-tests.sh"
VCAN_OUT="$PWD/target/vcan-out"
./scripts/vcan-tests.sh "$VCAN_OUT"
echo "== cargo test (release: the physics tests integrate real drops)"
# The Slurm tests start a real cluster, which needs root (slurmd, SlurmUser=root): as
# root a missing Slurm fails them instead of skipping them.
if [ "$(id -u)" -eq 0 ]; then export AMB_SLURM_REQUIRED=1; fi
AMB_VCAN_OUT="$VCAN_OUT" cargo test --workspace --release
echo "== fuzz the frame decoder and the candump reader (${AMB_FUZZ_SECONDS:-60} s per target)"
./scripts/fuzz.sh "${AMB_FUZZ_SECONDS:-60}"
echo "all tests passed"
