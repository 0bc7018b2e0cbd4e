#!/usr/bin/env bash
# The capture test on a real V4L2 driver: boots a small VM whose kernel loads the `vivid`
# virtual video driver with four capture devices, and runs `vivid-check` (host/src/bin/
# vivid_check.rs, with the host's C libraries) as the VM's only program. It negotiates
# formats, takes backgrounds, detects movement, groups frames, runs the live loop with its
# page on loopback and unplugs a camera mid-run. Called by tests/run.sh; runs alone too.
#
# Installs when missing: QEMU (tests/qemu.sh), busybox-static, cpio, kmod, libclang-dev (apt),
# and downloads the Debian kernel image package once into target/vivid-cache/.
set -euo pipefail
cd "$(dirname "$0")/../.."

say() { printf '  vivid: %s\n' "$*"; }

SUDO=""
if [ "$(id -u)" != 0 ]; then SUDO=sudo; fi
need=()
[ -x /bin/busybox ] || need+=(busybox-static)
command -v cpio >/dev/null 2>&1 || need+=(cpio)
command -v depmod >/dev/null 2>&1 || need+=(kmod)
ls /usr/lib/llvm-*/lib/libclang.so >/dev/null 2>&1 || need+=(libclang-dev)
if [ ${#need[@]} -gt 0 ]; then
    say "installing ${need[*]}"
    $SUDO apt-get update -qq
    DEBIAN_FRONTEND=noninteractive $SUDO apt-get install -y -qq "${need[@]}" >/dev/null
fi
# shellcheck source=tests/qemu.sh
source tests/qemu.sh
ensure_qemu

# vivid and what it needs, in load order.
MODULES="rc-core cec mc videodev videobuf2-common videobuf2-v4l2 videobuf2-memops \
videobuf2-vmalloc videobuf2-dma-contig v4l2-dv-timings v4l2-tpg vivid"
TARGET_DIR="${CARGO_TARGET_DIR:-target}"
CACHE="$TARGET_DIR/vivid-cache"
WORK="$TARGET_DIR/vivid-vm"
mkdir -p "$CACHE"

# The kernel: the one linux-image-amd64 depends on, unpacked once.
PKG=$(apt-cache depends linux-image-amd64 2>/dev/null | awk '/Depends: linux-image-[0-9]/ {print $2; exit}')
if [ -z "$PKG" ]; then
    echo "error: apt cannot resolve linux-image-amd64 (no Debian package lists?)" >&2
    exit 1
fi
KVER=${PKG#linux-image-}
if [ ! -f "$CACHE/$KVER/boot/vmlinuz-$KVER" ]; then
    say "downloading $PKG"
    rm -rf "$CACHE/$KVER" "$CACHE"/*.deb
    (cd "$CACHE" && apt-get download "$PKG" >/dev/null 2>&1)
    dpkg -x "$CACHE"/"$PKG"_*.deb "$CACHE/$KVER"
    rm -f "$CACHE"/*.deb
    # Keep the kernel and these modules only: the whole package unpacks to about 400 MB.
    gone=()
    for m in $MODULES; do gone+=(! -name "$m.ko*"); done
    find "$CACHE/$KVER" -type f ! -path "*/boot/vmlinuz-$KVER" "${gone[@]}" -delete
fi
KERNEL="$CACHE/$KVER/boot/vmlinuz-$KVER"
MODDIR="$CACHE/$KVER/lib/modules/$KVER"

say "building vivid-check and the demo LUT"
cargo build -q -p freespace-host --features v4l --bin vivid-check
BIN="$TARGET_DIR/debug/vivid-check"
rm -rf "$WORK"
mkdir -p "$WORK/root"/{bin,dev,proc,sys,tmp,modules,site}
cargo run -q -p freespace-host -- lutgen luts/demo/site.toml -o "$WORK/root/site/demo.lut" >/dev/null
cp luts/demo/site.toml luts/demo/cam*.toml "$WORK/root/site/"
cp "$BIN" "$WORK/root/vivid-check"
# The host's C libraries and loader at their own paths: the VM runs the binary as built, with
# no second static build of every crate.
for lib in $(ldd "$BIN" | awk '$3 ~ /^\// {print $3} $1 ~ /^\// {print $1}'); do
    mkdir -p "$WORK/root$(dirname "$lib")"
    cp -L "$lib" "$WORK/root$lib"
done
cp /bin/busybox "$WORK/root/bin/busybox"

for m in $MODULES; do
    f=$(find "$MODDIR" -name "$m.ko*" | head -n1)
    if [ -z "$f" ]; then
        echo "error: module $m not found in $PKG (delete $CACHE to unpack it again)" >&2
        exit 1
    fi
    case "$f" in
        *.xz) xz -dc "$f" >"$WORK/root/modules/$m.ko" ;;
        *.zst) zstd -qdc "$f" >"$WORK/root/modules/$m.ko" ;;
        *) cp "$f" "$WORK/root/modules/$m.ko" ;;
    esac
done

cat >"$WORK/root/init" <<EOF
#!/bin/busybox sh
/bin/busybox --install -s /bin
mount -t proc proc /proc
mount -t sysfs sys /sys
mount -t devtmpfs dev /dev
mount -t tmpfs tmp /tmp
ifconfig lo 127.0.0.1 up
for m in $MODULES; do
    if [ \$m = vivid ]; then
        insmod /modules/vivid.ko n_devs=4 node_types=0x1,0x1,0x1,0x1
    else
        insmod /modules/\$m.ko
    fi || echo "insmod \$m failed"
done
for i in 1 2 3 4 5 6 7 8 9 10; do [ -e /dev/video3 ] && break; sleep 0.5; done
/vivid-check /site/site.toml /site/demo.lut /tmp/vivid
echo "vivid-check exited with \$?"
poweroff -f
EOF
chmod +x "$WORK/root/init"
(cd "$WORK/root" && find . | cpio -o -H newc --quiet | gzip -1 >"../initrd.gz")

say "booting $KVER with vivid n_devs=4 (QEMU, software emulation)"
LOG="$WORK/serial.log"
set +e
timeout 600 qemu-system-x86_64 -machine q35 -accel tcg -cpu max -smp 2 -m 1536 \
    -nographic -no-reboot -kernel "$KERNEL" -initrd "$WORK/initrd.gz" \
    -append "console=ttyS0 quiet loglevel=3 panic=-1" </dev/null >"$LOG" 2>&1
rc=$?
set -e
grep -E '^(vivid-check|live|VIVID-CHECK|insmod)' "$LOG" | tr -d '\r' || true
if grep -q '^VIVID-CHECK PASS' "$LOG"; then
    say "passed"
    exit 0
fi
echo "error: the vivid VM test failed (QEMU exit $rc); serial log: $LOG" >&2
tail -n 30 "$LOG" >&2
exit 1
