#!/usr/bin/env bash
# Run a shell script inside a throw-away QEMU guest that has SocketCAN (vcan), and bring
# its results back to the host.
#
# Why: the host kernel of our machines is built without CAN, so vcan0 cannot be created
# here. Debian's stock kernel has it; this script boots that kernel under QEMU (TCG,
# software emulation) with a small busybox initramfs, creates the vcan interfaces, runs
# the given script and ships everything the script wrote under /work/out back to the
# host. See ../shared/notes/vcan-vm.md for what was measured.
#
# How results come back: after the script, the guest's /init writes a tar of /work/out
# raw onto a sparse virtio-blk disk (/dev/vda) and prints its length and md5 on the
# serial console, which is QEMU's stdout; the host checks and unpacks it. If the disk is
# missing or fails, the tar goes gzip'd and base64-encoded over the console between
# marker lines instead (about 0.6 MB/s of base64 under TCG, so slow for big results).
# The guest script's stdout+stderr and its exit status travel on the console, framed
# by markers that carry a random per-run nonce.
#
# Usage:
#   scripts/vcan-guest.sh --out DIR [--bin PATH]... [--file PATH]... [--vcan N]
#                         [--timeout SECONDS] -- GUEST_SHELL_SCRIPT
#
#   --out DIR       host folder that receives the guest's /work/out (created if missing;
#                   existing files are kept unless the guest overwrites them), plus
#                   guest.log (the guest script's stdout+stderr) and console.log (the
#                   whole serial console, without the result payload). Both names are
#                   reserved: a guest file out/guest.log or out/console.log is replaced.
#   --bin PATH      an executable, copied to /bin/<basename> in the guest (repeatable).
#                   Static binaries are best (for Rust: RUSTFLAGS='-C
#                   target-feature=+crt-static' cargo build --release --target
#                   x86_64-unknown-linux-gnu); for dynamic ones the libraries that ldd
#                   lists are copied as well.
#   --file PATH     a file or folder, copied to /work/<basename> in the guest (repeatable).
#   --vcan N        number of vcan interfaces vcan0..vcan{N-1} (default 2), each up with
#                   MTU 72 (CAN FD).
#   --timeout S     wall-clock limit for the whole run, boot included (default 300).
#   GUEST_SHELL_SCRIPT
#                   busybox-sh script text (one argument; '-' reads it from stdin). It runs
#                   with /work as cwd and /work/out already created; `set -e` is up to
#                   the script. Any process it leaves running is killed when it exits.
#
# In the guest: busybox (all applets in /bin), iproute2's ip and tc (with the tbf
# qdisc module, to make a slow bus whose transmit queue fills), candump, canplayer,
# cansend, cangen; proc, sys, devtmpfs on /dev, tmpfs on /tmp, /dev/shm and /run;
# lo up; no other network; /dev/vda is the result disk (leave it alone).
# PATH=/bin:/sbin, HOME=/tmp. Debian's busybox ash runs its applets before searching
# PATH, so the script's shell gets functions for the binaries in /bin that share an
# applet's name (ip -> iproute2's /bin/ip, any such --bin); programs that exec "ip"
# through PATH get iproute2's as well.
#
# Exit status: the guest script's exit status; 124 on timeout (the guest stops the
# script shortly before the deadline so that partial results still come back, and
# the host kills QEMU at the deadline); 125 if the guest never reported (boot or setup
# failure, kernel panic, truncated console); 2 on bad usage.
#
# Environment:
#   VCAN_GUEST_MEM=MB     guest RAM (default 512, or 1024 when the initramfs content
#                         exceeds 200 MB; the initramfs is unpacked into RAM).
#   VCAN_GUEST_SMP=N      guest CPUs (default 2).
#   VCAN_GUEST_TRANSPORT=serial
#                         results over the serial console only (default: disk).
#   VCAN_GUEST_OUT_MB=MB  size of the sparse result disk (default 4096). /work/out
#                         lives in guest RAM: raise VCAN_GUEST_MEM for big results.
#   VCAN_GUEST_STREAM=0   do not echo the guest script's output live to stderr.
#   VCAN_GUEST_VERBOSE=1  echo the whole serial console live to stderr instead.
#   VCAN_GUEST_KEEP=1     keep the temporary folder (initramfs, raw console) and say where.
#   XDG_CACHE_HOME        the base initramfs (busybox, modules, can-utils, ip, libraries)
#                         is cached in ${XDG_CACHE_HOME:-$HOME/.cache}/amb-hil-vcan/<kernel>/.
#
# Missing Debian packages (qemu-system-x86 linux-image-amd64 busybox-static cpio
# can-utils iproute2) are installed with apt-get (apt-get update first), with sudo when
# not root.
#
# Example:
#   scripts/vcan-guest.sh --out /tmp/r --bin target/x86_64-unknown-linux-gnu/release/foo \
#     -- 'candump -L vcan0 > out/dump.log & sleep 0.3; foo --iface vcan0; kill %1'
set -euo pipefail

PROG=vcan-guest
# Bump when the layout of the base initramfs changes, so that old caches are not used.
BASE_FORMAT=3

die() { echo "$PROG: $*" >&2; exit 2; }
note() { echo "$PROG: $*" >&2; }

usage() { sed -n '2,/^set -euo/p' "$0" | grep '^#' | sed 's/^# \{0,1\}//' >&2; exit 2; }

# ---------------------------------------------------------------------------- arguments
OUT=""
BINS=()
FILES=()
NVCAN=2
TIMEOUT=300
SCRIPT=""
HAVE_SCRIPT=0
while [ $# -gt 0 ]; do
  case "$1" in
    --out) [ $# -ge 2 ] || die "--out needs a folder"; OUT=$2; shift 2 ;;
    --bin) [ $# -ge 2 ] || die "--bin needs a path"; BINS+=("$2"); shift 2 ;;
    --file) [ $# -ge 2 ] || die "--file needs a path"; FILES+=("$2"); shift 2 ;;
    --vcan) [ $# -ge 2 ] || die "--vcan needs a number"; NVCAN=$2; shift 2 ;;
    --timeout) [ $# -ge 2 ] || die "--timeout needs seconds"; TIMEOUT=$2; shift 2 ;;
    -h|--help) usage ;;
    --)
      shift
      [ $# -eq 1 ] || die "exactly one guest script argument expected after -- (got $#)"
      SCRIPT=$1; HAVE_SCRIPT=1; shift ;;
    *) die "unknown argument '$1' (see --help)" ;;
  esac
done
[ -n "$OUT" ] || die "--out DIR is required (see --help)"
[ "$HAVE_SCRIPT" -eq 1 ] || die "missing -- GUEST_SHELL_SCRIPT (see --help)"
if [ "$SCRIPT" = "-" ]; then SCRIPT=$(cat); fi
[[ "$NVCAN" =~ ^[0-9]+$ ]] || die "--vcan must be a non-negative integer"
if ! [[ "$TIMEOUT" =~ ^[0-9]+$ ]] || [ "$TIMEOUT" -eq 0 ]; then
  die "--timeout must be a positive integer (seconds)"
fi
if [ -n "${VCAN_GUEST_MEM:-}" ]; then
  [[ "$VCAN_GUEST_MEM" =~ ^[0-9]+$ ]] || die "VCAN_GUEST_MEM must be megabytes (an integer)"
fi
SMP=${VCAN_GUEST_SMP:-2}
[[ "$SMP" =~ ^[1-9][0-9]*$ ]] || die "VCAN_GUEST_SMP must be a positive integer"
TRANSPORT=${VCAN_GUEST_TRANSPORT:-disk}
case "$TRANSPORT" in disk|serial) ;; *) die "VCAN_GUEST_TRANSPORT must be disk or serial" ;; esac
OUT_DISK_MB=${VCAN_GUEST_OUT_MB:-4096}
[[ "$OUT_DISK_MB" =~ ^[1-9][0-9]*$ ]] || die "VCAN_GUEST_OUT_MB must be a positive integer (MB)"
for b in "${BINS[@]+"${BINS[@]}"}"; do
  if ! [ -f "$b" ] || ! [ -x "$b" ]; then die "--bin $b: not an executable file"; fi
  case "$(basename "$b")" in
    busybox|sh|init) die "--bin $b: the name $(basename "$b") is reserved in the guest" ;;
  esac
done
for f in "${FILES[@]+"${FILES[@]}"}"; do
  [ -e "$f" ] || die "--file $f: no such file or folder"
  case "$(basename "$f")" in
    out) die "--file $f: /work/out is the result folder; use another name" ;;
  esac
done

SUDO=""
if [ "$(id -u)" -ne 0 ] && command -v sudo >/dev/null 2>&1; then SUDO="sudo"; fi

# ----------------------------------------------------------------------- host packages
# The newest installed Debian kernel whose modules include SocketCAN.
find_kernel() {
  local v ver
  # shellcheck disable=SC2012  # names are plain, version sort is what we want
  for v in $(ls -1 /boot/vmlinuz-*-amd64 2>/dev/null | sort -rV); do
    ver=${v#/boot/vmlinuz-}
    if [ -d "/lib/modules/$ver/kernel/net/can" ] && [ -r "$v" ]; then
      echo "$ver"; return 0
    fi
  done
  return 1
}

PACKAGES=(qemu-system-x86 linux-image-amd64 busybox-static cpio can-utils iproute2)
missing=()
for p in "${PACKAGES[@]}"; do
  dpkg -s "$p" >/dev/null 2>&1 || missing+=("$p")
done
if [ ${#missing[@]} -eq 0 ] && ! find_kernel >/dev/null; then missing=(linux-image-amd64); fi
if [ ${#missing[@]} -gt 0 ]; then
  note "installing Debian packages: ${missing[*]}"
  $SUDO apt-get update -q >&2
  DEBIAN_FRONTEND=noninteractive $SUDO apt-get install -y -q --no-install-recommends \
    "${missing[@]}" >&2
fi
KVER=$(find_kernel) || die "no /boot/vmlinuz-*-amd64 with /lib/modules/<version>/kernel/net/can"
KERNEL=/boot/vmlinuz-$KVER
MODDIR=/lib/modules/$KVER
QEMU=$(command -v qemu-system-x86_64) || die "qemu-system-x86_64 not found"
BUSYBOX=""
for c in /bin/busybox /usr/bin/busybox; do [ -x "$c" ] && { BUSYBOX=$c; break; }; done
[ -n "$BUSYBOX" ] || die "busybox not found"
IP=""
for c in /usr/sbin/ip /sbin/ip /usr/bin/ip /bin/ip; do
  if [ -x "$c" ] && [ "$(readlink -f "$c")" != "$(readlink -f "$BUSYBOX")" ]; then IP=$c; break; fi
done
[ -n "$IP" ] || die "iproute2's ip not found"
TC=""
for c in /usr/sbin/tc /sbin/tc /usr/bin/tc /bin/tc; do
  if [ -x "$c" ] && [ "$(readlink -f "$c")" != "$(readlink -f "$BUSYBOX")" ]; then TC=$c; break; fi
done
[ -n "$TC" ] || die "iproute2's tc not found"
CAN_UTILS=()
for t in candump canplayer cansend cangen; do
  c=$(command -v "$t") || die "$t not found (can-utils)"
  CAN_UTILS+=("$c")
done

# ---------------------------------------------------------------------- helper functions
# The shared libraries (and the dynamic loader) that ldd lists for $1, one a line;
# nothing for a static binary.
libs_of() {
  { ldd "$1" 2>/dev/null || true; } | awk '/=> \// { print $3; next } /^[ \t]*\// { print $1 }'
}

# Copy the libraries of $1 into the root $2 at the paths ldd shows, with /usr/lib folded
# into /lib (the guest has one /lib; /usr/lib is a symlink to it in the base archive).
# Libraries whose guest path is listed in the file $3 (if given) are skipped.
copy_libs() {
  local bin=$1 root=$2 skip=${3:-/dev/null} lib dst
  while read -r lib; do
    [ -n "$lib" ] || continue
    dst=${lib#/usr}
    if grep -qxF "$dst" "$skip" || [ -e "$root$dst" ]; then continue; fi
    mkdir -p "$root$(dirname "$dst")"
    cp -L "$lib" "$root$dst"
  done < <(libs_of "$bin")
}

# Module file (relative to $MODDIR, as in modules.dep) for the module name $1.
module_path() {
  awk -F: -v n="$1" '{ f = $1; sub(/.*\//, "", f); sub(/\.ko(\.[a-z]+)?$/, "", f);
                       if (f == n) { print $1; exit } }' "$MODDIR/modules.dep"
}

# Module files in load order for the names given: dependencies first, each once.
module_load_order() {
  local name path deps d i
  local -a order=()
  for name in "$@"; do
    path=$(module_path "$name")
    [ -n "$path" ] || die "module $name not in $MODDIR/modules.dep"
    deps=$(awk -F': *' -v p="$path" '$1 == p { print $2; exit }' "$MODDIR/modules.dep")
    # modules.dep lists the dependencies so that the last one is loaded first.
    # shellcheck disable=SC2206  # plain paths, word splitting intended
    local -a dl=($deps)
    for ((i = ${#dl[@]} - 1; i >= 0; i--)); do order+=("${dl[i]}"); done
    order+=("$path")
  done
  local -A seen=()
  for d in "${order[@]}"; do
    [ -n "${seen[$d]:-}" ] && continue
    seen[$d]=1
    echo "$d"
  done
}

# Uncompressed copy of the module $1 (path relative to $MODDIR) at $2: busybox insmod
# cannot load .ko.xz / .ko.zst / .ko.gz.
decompress_module() {
  local src=$MODDIR/$1 dst=$2
  case "$src" in
    *.ko) cp "$src" "$dst" ;;
    *.ko.xz)
      if command -v xz >/dev/null 2>&1; then xz -dc "$src" >"$dst"; else "$BUSYBOX" xzcat "$src" >"$dst"; fi ;;
    *.ko.gz) gzip -dc "$src" >"$dst" ;;
    *.ko.zst)
      if ! command -v zstd >/dev/null 2>&1; then
        note "installing zstd to decompress kernel modules"
        DEBIAN_FRONTEND=noninteractive $SUDO apt-get install -y -q --no-install-recommends zstd >&2
      fi
      zstd -q -dc "$src" >"$dst" ;;
    *) die "unknown module format: $src" ;;
  esac
}

# newc cpio of the folder $1, gzip'd, at $2.
pack() {
  (cd "$1" && find . -mindepth 1 | LC_ALL=C sort | cpio --quiet -o -H newc -R 0:0) | gzip -1 >"$2"
}

# ------------------------------------------------------------------------ base initramfs
# busybox, iproute2's ip, can-utils, their libraries and the CAN modules; cached per
# kernel version and keyed by the identity of every host file that goes into it.
MODULES=()
mods=$(module_load_order can can-raw can-dev vcan sch_tbf)
mapfile -t MODULES <<<"$mods"
# virtio-blk for the result disk (see "results" below); optional in the guest.
DISK_MODULES=()
mods=$(module_load_order virtio_pci virtio_blk)
mapfile -t DISK_MODULES <<<"$mods"
base_sources=("$BUSYBOX" "$IP" "$TC" "${CAN_UTILS[@]}")
key_input=$(
  echo "format $BASE_FORMAT kernel $KVER"
  for f in "${base_sources[@]}"; do stat -L -c '%n %s %Y' "$f"; done
  for m in "${MODULES[@]}" "${DISK_MODULES[@]}"; do stat -L -c '%n %s %Y' "$MODDIR/$m"; done
  for f in "${base_sources[@]}"; do libs_of "$f"; done | sort -u \
    | while read -r l; do stat -L -c '%n %s %Y' "$l"; done
)
KEY=$(printf '%s\n' "$key_input" | sha256sum | cut -c1-16)
CACHE=${XDG_CACHE_HOME:-$HOME/.cache}/amb-hil-vcan/$KVER
BASE=$CACHE/base-$KEY.cpio.gz
BASE_SIZE=$CACHE/base-$KEY.size
BASE_LIST=$CACHE/base-$KEY.files

WORK=$(mktemp -d "${TMPDIR:-/tmp}/vcan-guest.XXXXXX")
QPID=""
# shellcheck disable=SC2317  # called from the EXIT trap
cleanup() {
  if [ -n "$QPID" ]; then kill -TERM "$QPID" 2>/dev/null || true; fi
  if [ "${VCAN_GUEST_KEEP:-0}" = 1 ]; then note "kept $WORK"; else rm -rf "$WORK"; fi
}
trap cleanup EXIT
trap 'exit 130' INT
trap 'exit 143' TERM

if [ ! -s "$BASE" ] || [ ! -s "$BASE_SIZE" ] || [ ! -s "$BASE_LIST" ]; then
  note "building base initramfs for kernel $KVER (cached in $CACHE)"
  R=$WORK/base
  mkdir -p "$R"/{bin,sbin,dev,proc,sys,tmp,run,work,etc,lib/modules,lib64,usr}
  ln -s ../lib "$R/usr/lib"
  ln -s ../bin "$R/usr/bin"
  ln -s ../sbin "$R/usr/sbin"
  cp "$BUSYBOX" "$R/bin/busybox"
  ln -s busybox "$R/bin/sh"   # for /init's #!/bin/sh; the other applets are linked by /init
  # A console node so that the kernel can give /init its stdin/stdout/stderr before
  # devtmpfs is mounted (needs root; /init re-opens /dev/console after mounting anyway).
  mknod -m 600 "$R/dev/console" c 5 1 2>/dev/null || true
  cp -L "$IP" "$R/bin/ip"
  copy_libs "$IP" "$R"
  cp -L "$TC" "$R/bin/tc"
  copy_libs "$TC" "$R"
  for c in "${CAN_UTILS[@]}"; do
    cp -L "$c" "$R/bin/$(basename "$c")"
    copy_libs "$c" "$R"
  done
  : >"$R/lib/modules/load-order"
  for m in "${MODULES[@]}"; do
    b=$(basename "$m"); b=${b%.xz}; b=${b%.zst}; b=${b%.gz}
    decompress_module "$m" "$R/lib/modules/$b"
    echo "$b" >>"$R/lib/modules/load-order"
  done
  : >"$R/lib/modules/load-order.disk"
  for m in "${DISK_MODULES[@]}"; do
    b=$(basename "$m"); b=${b%.xz}; b=${b%.zst}; b=${b%.gz}
    decompress_module "$m" "$R/lib/modules/$b"
    echo "$b" >>"$R/lib/modules/load-order.disk"
  done
  mkdir -p "$CACHE"
  pack "$R" "$WORK/base.cpio.gz"
  (cd "$R" && find . -mindepth 1 ! -type d | sed 's|^\.||' | LC_ALL=C sort) >"$WORK/base.files"
  du -sb "$R" | cut -f1 >"$WORK/base.size"
  # Atomic replacement, so that concurrent runs never see half a cache entry.
  mv -f "$WORK/base.files" "$BASE_LIST"
  mv -f "$WORK/base.size" "$BASE_SIZE"
  mv -f "$WORK/base.cpio.gz" "$BASE"
  # Drop stale entries of the same kernel (other keys).
  find "$CACHE" -maxdepth 1 -name 'base-*' ! -name "base-$KEY.*" -delete 2>/dev/null || true
  rm -rf "$R"
fi

# ------------------------------------------------------------------- per-run initramfs
# /init, the guest script, the --bin and --file payload. Appended as a second gzip'd
# cpio archive: the kernel unpacks concatenated archives in order.
NONCE=$(od -An -N8 -tx1 /dev/urandom | tr -d ' \n')
M="@@vcan-guest-$NONCE"
R=$WORK/run
mkdir -p "$R/bin" "$R/work" "$R/etc/vcan-guest"
for b in "${BINS[@]+"${BINS[@]}"}"; do
  cp -L "$b" "$R/bin/$(basename "$b")"
  chmod 755 "$R/bin/$(basename "$b")"
  # Libraries of dynamic binaries, unless the base already has them.
  copy_libs "$b" "$R" "$BASE_LIST"
done
for f in "${FILES[@]+"${FILES[@]}"}"; do
  cp -rL "$f" "$R/work/$(basename "$f")"
done
printf '%s\n' "$SCRIPT" >"$R/etc/vcan-guest/script.sh"
# Guest-side deadline: the guest stops the script when this many seconds of its own
# uptime have passed, leaving time to send the results before the host kills QEMU.
margin=$((TIMEOUT / 10)); [ "$margin" -lt 10 ] && margin=10; [ "$margin" -gt 60 ] && margin=60
deadline=$((TIMEOUT - margin)); [ "$deadline" -lt $((TIMEOUT / 2)) ] && deadline=$((TIMEOUT / 2))
cat >"$R/etc/vcan-guest/config" <<EOF
M='$M'
NVCAN=$NVCAN
DEADLINE=$deadline
TRANSPORT=$TRANSPORT
EOF

cat >"$R/init" <<'INIT'
#!/bin/sh
# /init of the vcan guest (written by scripts/vcan-guest.sh).
/bin/busybox mkdir -p /proc /sys /dev /tmp /run /work/out
/bin/busybox mount -t proc proc /proc
/bin/busybox mount -t sysfs sysfs /sys
/bin/busybox mount -t devtmpfs devtmpfs /dev
exec </dev/console >/dev/console 2>&1
read -r t0 _ </proc/uptime
# All applets as symlinks; existing files (ip, the --bin payload) are kept.
/bin/busybox --install -s /bin
export PATH=/bin:/sbin HOME=/tmp
# shellcheck source=/dev/null
. /etc/vcan-guest/config
mkdir -p /dev/shm /dev/pts
mount -t tmpfs tmpfs /tmp
mount -t tmpfs tmpfs /dev/shm
mount -t tmpfs tmpfs /run
mount -t devpts devpts /dev/pts 2>/dev/null

fail() {
  echo "$M:setup-failed: $*"
  echo 1 >/proc/sys/kernel/printk
  sleep 0.3
  reboot -f
}

while read -r m; do
  insmod "/lib/modules/$m" || fail "insmod $m"
done </lib/modules/load-order
/bin/ip link set lo up || fail "ip link set lo up"
i=0
while [ "$i" -lt "$NVCAN" ]; do
  /bin/ip link add dev "vcan$i" type vcan || fail "ip link add vcan$i"
  /bin/ip link set "vcan$i" mtu 72 || fail "ip link set vcan$i mtu 72"
  /bin/ip link set "vcan$i" up || fail "ip link set vcan$i up"
  i=$((i + 1))
done

# The result disk (virtio-blk, raw, no file system) is set up while the script runs;
# it is optional, the serial console is the fallback.
dpid=""
if [ "$TRANSPORT" = disk ]; then
  (
    while read -r m; do
      insmod "/lib/modules/$m" || exit 1
    done </lib/modules/load-order.disk
    i=0
    while [ ! -b /dev/vda ] && [ "$i" -lt 100 ]; do sleep 0.1; i=$((i + 1)); done
    [ -b /dev/vda ]
  ) </dev/null &
  dpid=$!
fi

# Debian's busybox ash runs its own applets before searching PATH, so a bare `ip` in a
# script would be busybox's ip, not iproute2's. The script's shell gets a function for
# every real binary in /bin whose name is also an applet (ip, --bin payload).
applets=" $(busybox --list | tr '\n' ' ') "
: >/etc/vcan-guest/prelude.sh
for f in /bin/*; do
  n=${f#/bin/}
  if [ ! -f "$f" ] || [ -L "$f" ] || [ "$n" = busybox ]; then continue; fi
  case "$applets" in
    *" $n "*) echo "$n() { $f \"\$@\"; }" >>/etc/vcan-guest/prelude.sh ;;
  esac
done

cd /work || fail "cd /work"
read -r t1 _ </proc/uptime
echo "vcan-guest: uptime $t0 s at /init, $t1 s with vcan up"
echo "$M:script-begin"
sh -c '. /etc/vcan-guest/prelude.sh; . /etc/vcan-guest/script.sh' vcan-guest-script </dev/null &
spid=$!
(
  up=$(cut -d. -f1 /proc/uptime)
  left=$((DEADLINE - up))
  [ "$left" -lt 1 ] && left=1
  sleep "$left"
  touch /tmp/.vcan-guest-timeout
  kill -TERM "$spid" 2>/dev/null
  sleep 2
  kill -KILL "$spid" 2>/dev/null
) </dev/null >/dev/null 2>&1 &
wpid=$!
wait "$spid"
rc=$?
kill "$wpid" 2>/dev/null
[ -e /tmp/.vcan-guest-timeout ] && rc=124
# No newline before the marker: the host takes what precedes it on the line as the
# script's last, unterminated output line.
echo "$M:script-end"
read -r t2 _ </proc/uptime
echo "vcan-guest: uptime $t2 s at script exit"
DISK=""
if [ -n "$dpid" ]; then
  if wait "$dpid"; then DISK=/dev/vda; else echo "vcan-guest: no result disk, results go over the serial console"; fi
fi
# Whatever the script left running is stopped, so that nothing writes into the payload.
kill -KILL -1 2>/dev/null
sleep 0.1
echo 1 >/proc/sys/kernel/printk
sent=0
if [ -n "$DISK" ]; then
  # The tar stream goes raw onto the disk; its length and md5 go over the console,
  # so that the host can check what it reads back.
  mkfifo /tmp/.vcan-count
  wc -c </tmp/.vcan-count >/tmp/.vcan-bytes &
  # shellcheck disable=SC3040  # busybox ash has pipefail
  set -o pipefail
  if sum=$(tar -C /work/out -cf - . | tee "$DISK" /tmp/.vcan-count | md5sum); then
    wait
    sync
    echo "$M:disk:$(cat /tmp/.vcan-bytes):${sum%% *}"
    sent=1
  else
    wait
    echo "vcan-guest: writing the result disk failed, results go over the serial console"
  fi
  # shellcheck disable=SC3040
  set +o pipefail
fi
if [ "$sent" = 0 ]; then
  echo "$M:out-begin"
  tar -C /work/out -cf - . | gzip | base64
  echo "$M:out-end"
fi
echo "$M:exit:$rc"
# Let the UART drain before the power goes.
sleep 0.3
reboot -f
INIT
chmod 755 "$R/init"
pack "$R" "$WORK/run.cpio.gz"
cat "$BASE" "$WORK/run.cpio.gz" >"$WORK/initramfs.cpio.gz"

payload=$(($(cat "$BASE_SIZE") + $(du -sb "$R" | cut -f1)))
if [ -n "${VCAN_GUEST_MEM:-}" ]; then
  MEM=$VCAN_GUEST_MEM
elif [ "$payload" -gt $((200 * 1024 * 1024)) ]; then
  MEM=1024
else
  MEM=512
fi
rm -rf "$R"

# ------------------------------------------------------------------------------- boot
mkdir -p "$OUT"
DISK_ARGS=()
if [ "$TRANSPORT" = disk ]; then
  # Sparse: takes host disk space only for what the guest writes.
  truncate -s "${OUT_DISK_MB}M" "$WORK/out.img"
  DISK_ARGS=(-drive "file=$WORK/out.img,format=raw,if=virtio")
fi
RAW=$WORK/console.raw
: >"$RAW"
start=$(date +%s.%N)
timeout -k 10 "$TIMEOUT" "$QEMU" -accel tcg -smp "$SMP" -m "$MEM" \
  -nographic -no-reboot -nic none \
  -kernel "$KERNEL" -initrd "$WORK/initramfs.cpio.gz" "${DISK_ARGS[@]+"${DISK_ARGS[@]}"}" \
  -append "console=ttyS0 quiet panic=-1" \
  </dev/null >"$RAW" 2>"$WORK/qemu.stderr" &
QPID=$!

# Live view of the console while QEMU runs.
SPID=""
if [ "${VCAN_GUEST_VERBOSE:-0}" = 1 ]; then
  tail -n +1 -f --pid="$QPID" "$RAW" >&2 &
  SPID=$!
elif [ "${VCAN_GUEST_STREAM:-1}" != 0 ]; then
  tail -n +1 -f --pid="$QPID" "$RAW" | awk -v m="$M" '
    { sub(/\r$/, "") }
    index($0, m ":script-end") { i = index($0, m ":script-end"); if (i > 1) print "[guest] " substr($0, 1, i - 1); on = 0; fflush(); next }
    index($0, m ":script-begin") { on = 1; next }
    on { print "[guest] " $0; fflush() }' >&2 &
  SPID=$!
fi

set +e
wait "$QPID"
qrc=$?
set -e
QPID=""
if [ -n "$SPID" ]; then wait "$SPID" 2>/dev/null || true; fi
elapsed=$(awk -v s="$start" -v e="$(date +%s.%N)" 'BEGIN { printf "%.1f", e - s }')

# ------------------------------------------------------------------------------ results
tr -d '\r' <"$RAW" >"$WORK/console.txt"
# Guest script output: the lines between the begin and end markers; text before the end
# marker on its line is a last line without newline.
awk -v m="$M" '
  index($0, m ":script-end") { i = index($0, m ":script-end"); if (i > 1) printf "%s", substr($0, 1, i - 1); exit }
  on { print }
  index($0, m ":script-begin") { on = 1 }' "$WORK/console.txt" >"$WORK/guest.log"

have_out=0
via=""
disk=$(grep -oE "^$M:disk:[0-9]+:[0-9a-f]{32}\$" "$WORK/console.txt" | head -1 || true)
if [ -n "$disk" ]; then
  IFS=: read -r _ _ n sum <<<"$disk"
  if [ "$(head -c "$n" "$WORK/out.img" | md5sum | cut -d' ' -f1)" = "$sum" ] \
    && head -c "$n" "$WORK/out.img" | tar -xf - -C "$OUT"; then
    have_out=1
    via="result disk"
  else
    note "the result disk does not hold what the guest wrote ($n bytes, md5 $sum); $OUT lacks the guest's out/"
  fi
elif grep -qF "$M:out-end" "$WORK/console.txt"; then
  awk -v m="$M" '$0 == m ":out-end" { exit } on { print } $0 == m ":out-begin" { on = 1 }' \
    "$WORK/console.txt" | grep -E '^[A-Za-z0-9+/=]+$' >"$WORK/out.b64" || true
  if base64 -d "$WORK/out.b64" >"$WORK/out.tgz" 2>/dev/null && tar -xzf "$WORK/out.tgz" -C "$OUT"; then
    have_out=1
    via="serial console"
  else
    note "the result payload from the guest is damaged; $OUT lacks the guest's out/"
  fi
fi
cp "$WORK/guest.log" "$OUT/guest.log"
awk -v m="$M" '$0 == m ":out-begin" { skip = 1; print "[result payload: " m ":out-begin ... out-end]"; next }
  $0 == m ":out-end" { skip = 0; next } !skip' "$WORK/console.txt" >"$OUT/console.log"

rc=$(awk -v p="$M:exit:" 'index($0, p) == 1 { print substr($0, length(p) + 1); exit }' "$WORK/console.txt")
timed_out=0
if [ "$qrc" -eq 124 ] || [ "$qrc" -eq 137 ]; then timed_out=1; fi
if [ -n "$rc" ] && [ "$have_out" -eq 1 ]; then
  # A complete report counts even if QEMU then had to be killed.
  [ "$timed_out" -eq 1 ] && note "QEMU did not power off by itself and was killed after the guest reported"
  [ "$rc" = 124 ] && note "the guest script hit the guest-side deadline and was stopped"
  note "guest script exit $rc, $elapsed s wall (kernel $KVER, -m $MEM); results in $OUT (via $via)"
  exit "$rc"
fi
if [ "$timed_out" -eq 1 ]; then
  note "timeout after ${TIMEOUT} s; QEMU killed (partial guest.log and console.log in $OUT)"
  exit 124
fi
why=$(grep -oE "$M:setup-failed: .*" "$WORK/console.txt" | head -1 | sed "s/^$M:setup-failed: //" || true)
note "the guest never reported${why:+ (setup failed: $why)}; QEMU exit $qrc after $elapsed s. Console tail:"
tail -n 25 "$OUT/console.log" | sed 's/^/  | /' >&2
if [ -s "$WORK/qemu.stderr" ]; then sed 's/^/  qemu: /' "$WORK/qemu.stderr" >&2; fi
exit 125
