#!/usr/bin/env bash
# Cargo runner for the firmware: runs an ELF on QEMU's mps2-an386 (Cortex-M4F) with
# semihosting, decodes the defmt log on stdout with defmt-print when it is installed (else
# keeps the raw frames in <elf>.defmt), and exits with QEMU's status (the firmware's
# semihosting exit code). Extra arguments become the semihosting command line (after the
# program name, as QEMU's `-semihosting-config arg=`). `-icount shift=5` makes virtual time,
# and SysTick with it, advance by a fixed step per executed instruction (32 ns): runs are
# deterministic, and `bench` reads instruction counts (up to one factor) off SysTick.
# The board's UART0 (the firmware's output link) goes to QEMU's `-serial`: for the firmware
# binary `file:data/device.bin`, for the other ELFs nowhere, or wherever FIRMWARE_SERIAL says
# (a QEMU character device: `tcp:127.0.0.1:PORT,server=on,wait=on` for `freespace gateway
# --serial tcp:127.0.0.1:PORT`, `pty`, ...). The monitor is off, so stdout carries defmt alone.
set -uo pipefail
elf=$1
shift
semi="enable=on,target=native,arg=$(basename "$elf")"
for a in "$@"; do
    semi="$semi,arg=$a"
done
case $(basename "$elf") in
    freespace-firmware) serial=file:data/device.bin ;;
    *) serial=null ;;
esac
serial=${FIRMWARE_SERIAL:-$serial}
qemu=(qemu-system-arm -cpu cortex-m4 -machine mps2-an386 -nographic -monitor none
    -serial "$serial" -icount shift=5 -semihosting-config "$semi" -kernel "$elf")
if command -v defmt-print >/dev/null 2>&1; then
    "${qemu[@]}" | defmt-print -e "$elf"
    exit "${PIPESTATUS[0]}"
else
    echo "(defmt-print not installed: raw defmt log in $elf.defmt)" >&2
    "${qemu[@]}" >"$elf.defmt"
fi
