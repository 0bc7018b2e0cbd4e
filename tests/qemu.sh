# Sourced by tests/run.sh and tests/vivid/run.sh: `ensure_qemu` puts `qemu-system-arm` (the
# firmware's board) and `qemu-system-x86_64` (the camera VM) on PATH.
#
# When they are missing, Debian's `qemu-system-arm` and `qemu-system-x86` are installed with
# apt if apt can do so without removing anything. Some machines carry a newer `qemu-utils`
# (from a backports suite) that Debian's QEMU 7.2 packages cannot sit beside: apt would remove
# it, or stops with "pkgProblemResolver::Resolve generated breaks". Then the four QEMU packages
# are fetched with `apt-get download` and unpacked with `dpkg -x` into
# `$CARGO_TARGET_DIR/qemu-cache/root` (default `target/`), their shared libraries and the ROM
# packages `seabios` and `ipxe-qemu` are installed with apt (only those not installed yet,
# nothing upgraded or removed), and small wrappers in `qemu-cache/bin` run the unpacked
# binaries with the ROM search paths they need. Nothing of the machine's is changed but the
# added libraries.

qemu_say() { printf '  qemu: %s\n' "$*"; }

ensure_qemu() {
    local sudo="" want=()
    if [ "$(id -u)" != 0 ]; then sudo=sudo; fi
    command -v qemu-system-arm >/dev/null 2>&1 || want+=(qemu-system-arm)
    command -v qemu-system-x86_64 >/dev/null 2>&1 || want+=(qemu-system-x86)
    if [ ${#want[@]} -eq 0 ]; then
        return 0
    fi

    local cache
    cache="$(cd "${CARGO_TARGET_DIR:-target}" 2>/dev/null && pwd || echo "$PWD/target")/qemu-cache"
    if [ -x "$cache/bin/qemu-system-arm" ] && [ -x "$cache/bin/qemu-system-x86_64" ] \
        && "$cache/bin/qemu-system-arm" --version >/dev/null 2>&1; then
        export PATH="$cache/bin:$PATH"
        return 0
    fi

    $sudo apt-get update -qq
    local plan
    if plan=$($sudo apt-get install -s -y "${want[@]}" 2>&1) && ! grep -q '^Remv' <<<"$plan"; then
        qemu_say "installing ${want[*]}"
        DEBIAN_FRONTEND=noninteractive $sudo apt-get install -y -qq "${want[@]}" >/dev/null
        return 0
    fi
    qemu_say "apt cannot install ${want[*]} beside what this machine has:"
    grep -E '^(Remv|E:)|breaks' <<<"$plan" | sed 's/^/    /' | head -n 5
    qemu_say "unpacking Debian's QEMU into $cache instead"

    rm -rf "$cache"
    mkdir -p "$cache/debs" "$cache/root" "$cache/bin"
    # apt's sandbox user may not write into the cache: download as the caller.
    (cd "$cache/debs" && apt-get download -q \
        qemu-system-arm qemu-system-x86 qemu-system-common qemu-system-data 2>&1 \
        | grep -v '^W: Download is performed unsandboxed' || true)
    local deb
    for deb in "$cache"/debs/*.deb; do
        [ -e "$deb" ] || { echo "error: apt-get download fetched no QEMU package" >&2; return 1; }
        dpkg -x "$deb" "$cache/root"
    done

    # The binaries' own dependencies (libraries, seabios, ipxe-qemu), without the QEMU
    # packages themselves, installed only when not installed yet.
    local deps=() missing=() p
    mapfile -t deps < <(for deb in "$cache"/debs/qemu-system-arm_*.deb "$cache"/debs/qemu-system-x86_*.deb; do
        dpkg-deb -f "$deb" Depends
    done | tr ',' '\n' | sed 's/(.*)//; s/|.*//; s/[[:space:]]//g' | grep -v '^qemu-' | grep -v '^$' | sort -u)
    for p in "${deps[@]}"; do
        dpkg-query -W -f='${Status}' "$p" 2>/dev/null | grep -q 'install ok installed' || missing+=("$p")
    done
    if [ ${#missing[@]} -gt 0 ]; then
        if ! plan=$($sudo apt-get install -s -y --no-upgrade "${missing[@]}" 2>&1) \
            || grep -q '^Remv' <<<"$plan"; then
            echo "error: apt cannot install QEMU's libraries (${missing[*]}) without removing packages:" >&2
            grep -E '^(Remv|E:)' <<<"$plan" >&2 || true
            return 1
        fi
        qemu_say "installing QEMU's libraries and ROMs: ${missing[*]}"
        DEBIAN_FRONTEND=noninteractive $sudo apt-get install -y -qq --no-upgrade "${missing[@]}" >/dev/null
    fi

    local bin
    for bin in qemu-system-arm qemu-system-x86_64; do
        if [ ! -x "$cache/root/usr/bin/$bin" ]; then
            echo "error: $bin is not in the unpacked QEMU packages ($cache/root/usr/bin)" >&2
            return 1
        fi
        cat >"$cache/bin/$bin" <<EOF
#!/bin/sh
# Debian's QEMU unpacked by tests/qemu.sh; ROMs from the unpacked data, seabios and ipxe-qemu.
exec "$cache/root/usr/bin/$bin" -L "$cache/root/usr/share/qemu" -L /usr/share/seabios \\
    -L /usr/lib/ipxe/qemu "\$@"
EOF
        chmod +x "$cache/bin/$bin"
    done
    export PATH="$cache/bin:$PATH"
    qemu_say "$("$cache/bin/qemu-system-arm" --version | head -n 1)"
}
