#!/usr/bin/env bash
# The project's one test command: installs what it needs, then checks formatting, lints,
# runs every test, runs every fuzz target a few thousand times (tests/fuzz.sh), checks that
# the no_std crates build for the Cortex-M target, runs the firmware in QEMU, and the capture
# test on the kernel's vivid V4L2 driver in a VM.
set -euo pipefail
cd "$(dirname "$0")/.."

# Each step is headed by the minutes and seconds since the start.
step() { printf '\n==> [%d:%02d] %s\n' $((SECONDS / 60)) $((SECONDS % 60)) "$*"; }

# One-shot builds gain nothing from incremental caches, which were a third of the disk a
# run used.
export CARGO_INCREMENTAL="${CARGO_INCREMENTAL:-0}"

# A clean run builds about 2 GB (the firmware, the host with and without V4L2, the VM).
avail_mb=$(df -Pm . | awk 'NR == 2 {print $4}')
if [ "${avail_mb:-0}" -lt 3000 ]; then
    echo "warning: only ${avail_mb} MB free here; a clean test run writes about 2 GB" >&2
fi

if ! command -v cargo >/dev/null 2>&1; then
    echo "error: cargo not found; install Rust with rustup (https://rustup.rs)" >&2
    exit 1
fi

TARGET=thumbv7em-none-eabihf
if command -v rustup >/dev/null 2>&1; then
    if ! rustup target list --installed | grep -qx "$TARGET"; then
        step "installing the $TARGET target"
        rustup target add "$TARGET"
    fi
    for comp in rustfmt clippy; do
        if ! rustup component list --installed | grep -q "^$comp"; then
            step "installing $comp"
            rustup component add "$comp"
        fi
    done
fi

# Debian packages, installed only when missing: libclang-dev (bindgen for the v4l crate),
# chromium (the live page test), mosquitto (the broker of the nodes-and-fuser check) and
# mosquitto-clients (the subscriber of the firmware-to-gateway check), and for
# the vivid VM busybox-static, cpio, kmod. QEMU for the firmware and the VM comes from
# tests/qemu.sh (apt, or Debian's packages unpacked into the build directory when apt cannot
# install them beside the machine's own).
need=()
ls /usr/lib/llvm-*/lib/libclang.so >/dev/null 2>&1 || need+=(libclang-dev)
command -v chromium >/dev/null 2>&1 || need+=(chromium)
[ -x /usr/sbin/mosquitto ] || command -v mosquitto >/dev/null 2>&1 || need+=(mosquitto)
command -v mosquitto_sub >/dev/null 2>&1 || need+=(mosquitto-clients)
[ -x /bin/busybox ] || need+=(busybox-static)
command -v cpio >/dev/null 2>&1 || need+=(cpio)
command -v depmod >/dev/null 2>&1 || need+=(kmod)
if [ ${#need[@]} -gt 0 ]; then
    step "installing ${need[*]}"
    SUDO=""
    if [ "$(id -u)" != 0 ]; then SUDO=sudo; fi
    $SUDO apt-get update -qq
    DEBIAN_FRONTEND=noninteractive $SUDO apt-get install -y -qq "${need[@]}" >/dev/null
fi

# shellcheck source=tests/qemu.sh
source tests/qemu.sh
step "QEMU (qemu-system-arm, qemu-system-x86_64)"
ensure_qemu
command -v qemu-system-arm qemu-system-x86_64

step "cargo fmt --check"
cargo fmt --all -- --check

step "cargo clippy (host workspace, all targets)"
cargo clippy --workspace --all-targets -- -D warnings

step "cargo clippy (host with V4L2 capture)"
cargo clippy -p freespace-host --all-targets --features v4l -- -D warnings

step "cargo doc (no broken links or markup)"
RUSTDOCFLAGS="-D warnings" cargo doc -q --workspace --no-deps

step "cargo test (workspace; the live page test in headless Chromium)"
FREESPACE_REQUIRE_CHROMIUM=1 cargo test --workspace

step "cargo test (live loop with V4L2 capture built in)"
FREESPACE_REQUIRE_CHROMIUM=1 cargo test -p freespace-host --features v4l --test live

step "nodes and fuser over MQTT on a real mosquitto (passwords, ACL, a node killed, a broker restart, intruders, a stale LUT, zones, the fused page)"
cargo run -q -p freespace-host -- fuse-check

step "mqtts:// on a TLS mosquitto (the host with its tls feature: clippy, the test)"
cargo clippy -p freespace-host --features tls --all-targets -- -D warnings
cargo test -p freespace-host --features tls --test mqtts

step "fuzz targets (short runs)"
tests/fuzz.sh

step "no_std crates build for $TARGET"
cargo build -p freespace-luts -p freespace-core --target "$TARGET"
cargo clippy -p freespace-luts -p freespace-core --target "$TARGET" -- -D warnings

# ---- firmware: the Cortex-M4F binary in QEMU against the host ----
# Needs the toolchain firmware/rust-toolchain.toml names, with the target, rustfmt and clippy
# (rustup would install it on the first cargo command in firmware/, but not every rustup
# release does), and defmt-print and flip-link (cargo install, about 1.5 minutes and half a
# minute to build once); each installed when missing.
FW_TOOLCHAIN=$(sed -n 's/^channel = "\(.*\)"$/\1/p' firmware/rust-toolchain.toml)
if command -v rustup >/dev/null 2>&1; then
    fw_have="$(rustup target list --installed --toolchain "$FW_TOOLCHAIN" 2>/dev/null || true)
$(rustup component list --installed --toolchain "$FW_TOOLCHAIN" 2>/dev/null || true)"
    if ! grep -qx "$TARGET" <<<"$fw_have" || ! grep -q '^rustfmt' <<<"$fw_have" \
        || ! grep -q '^clippy' <<<"$fw_have"; then
        step "installing the firmware's toolchain $FW_TOOLCHAIN ($TARGET, rustfmt, clippy)"
        rustup toolchain install "$FW_TOOLCHAIN" --profile minimal \
            --component rustfmt,clippy --target "$TARGET"
    fi
fi
if ! command -v defmt-print >/dev/null 2>&1; then
    step "installing defmt-print (decodes the firmware's defmt log)"
    cargo install --locked defmt-print
fi
if ! command -v flip-link >/dev/null 2>&1; then
    step "installing flip-link (links the firmware with its stack below the statics)"
    cargo install --locked flip-link
fi

step "firmware data: small-node LUT, backgrounds, replay, expected map frames"
cargo run -q -p freespace-host -- export-firmware firmware/data

step "firmware: fmt, clippy ($TARGET), build"
(cd firmware && cargo fmt --check && cargo clippy --release --all-targets -- -D warnings \
    && cargo build --release)

step "firmware in QEMU (mps2-an386): replay the session, send map frames"
(cd firmware && cargo run --release)
step "device map frames against the host's, byte for byte"
cargo run -q -p freespace-host -- check-frames firmware/data/expected.bin firmware/data/device.bin

step "firmware's UART over TCP into freespace gateway and mosquitto, byte for byte"
tests/firmware_gateway.sh

FW_TARGET="${CARGO_TARGET_DIR:-firmware/target}"
step "the firmware in QEMU as one of three nodes, fused over MQTT with two host nodes (fuse-check on the small-node site)"
cargo run -q -p freespace-host -- fuse-check --site luts/small/site.toml \
    --firmware "$FW_TARGET/thumbv7em-none-eabihf/release/freespace-firmware"

step "firmware in QEMU: a bad LUT is a logged error and a non-zero exit"
if (cd firmware && cargo run --release -- truncate-lut); then
    echo "error: the firmware accepted a truncated LUT" >&2
    exit 1
fi

step "core unit tests on the target (defmt-test in QEMU)"
(cd firmware && cargo test --release)

step "long-term layers on the target: per-frame cost against the kernel (QEMU instruction counts)"
(cd firmware && cargo run -q --release --bin bench) | grep -v ' pass [0-9]* frame '

step "firmware budget (flash, static RAM, bytes per camera, inner loop)"
cargo run -q -p freespace-host -- budget \
    "$FW_TARGET/thumbv7em-none-eabihf/release/freespace-firmware" --data firmware/data

# ---- real cameras: vivid, the kernel's virtual V4L2 driver, in a VM ----
step "capture test on vivid (4 virtual cameras) in a QEMU VM"
tests/vivid/run.sh

du -sh "${CARGO_TARGET_DIR:-target}" firmware/target 2>/dev/null | sed 's/^/build output: /' || true
step "all checks passed"
