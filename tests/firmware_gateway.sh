#!/usr/bin/env bash
# The firmware's output link end to end, with real processes on loopback: the firmware runs in
# QEMU and writes its COBS-framed map frames to the board's UART0; QEMU serves that UART on a
# TCP port; `freespace gateway` reads the byte stream and publishes every good frame to a
# mosquitto broker; a subscriber (mosquitto_sub) writes the payloads back to back, which must
# be the host's frames (firmware/data/expected.bin) byte for byte.
#
# Needs: the firmware's data (`freespace export-firmware firmware/data`), qemu-system-arm
# (tests/qemu.sh), mosquitto and mosquitto_sub. Run from tests/run.sh after the firmware step.
set -euo pipefail
cd "$(dirname "$0")/.."

work=$(mktemp -d)
pids=()
cleanup() {
    for p in "${pids[@]}"; do kill "$p" 2>/dev/null || true; done
    wait 2>/dev/null || true
    rm -rf "$work"
}
trap cleanup EXIT

# A loopback port nobody listens on.
free_port() {
    local p
    for _ in $(seq 1 200); do
        p=$((20000 + RANDOM % 40000))
        if ! (exec 3<>"/dev/tcp/127.0.0.1/$p") 2>/dev/null; then
            echo "$p"
            return
        fi
    done
    echo "error: no free loopback port found" >&2
    exit 1
}

# Waits until `$1` (a file) contains `$2`, at most `$3` seconds.
wait_for() {
    for _ in $(seq 1 $(($3 * 10))); do
        if grep -q "$2" "$1" 2>/dev/null; then return 0; fi
        sleep 0.1
    done
    echo "error: gave up waiting for '$2' in $1:" >&2
    tail -n 20 "$1" >&2 || true
    exit 1
}

mosquitto=$(command -v mosquitto || echo /usr/sbin/mosquitto)
broker_port=$(free_port)
cat >"$work/mosquitto.conf" <<EOF
listener $broker_port 127.0.0.1
allow_anonymous true
persistence false
log_dest file $work/broker.log
log_type all
user $(id -un)
EOF
"$mosquitto" -c "$work/mosquitto.conf" &
pids+=($!)
wait_for "$work/broker.log" "Opening ipv4 listen socket on port $broker_port" 10

frames=$(tr -cd '\000' <firmware/data/expected.bin | wc -c)
topic="freespace/small-node/node/board/map"
mosquitto_sub -h 127.0.0.1 -p "$broker_port" -i checker -t "$topic" -N -C "$frames" -W 120 \
    >"$work/published.bin" &
sub=$!
pids+=($sub)
wait_for "$work/broker.log" "Sending SUBACK to checker" 10

uart_port=$(free_port)
(cd firmware && FIRMWARE_SERIAL="tcp:127.0.0.1:$uart_port,server=on,wait=on" \
    cargo run -q --release >"$work/firmware.log" 2>&1) &
board=$!
pids+=($board)
# QEMU waits for its first client, the gateway, before the board starts: wait until it
# listens (a probe connection would be that client).
listening() {
    local hex
    hex=$(printf '%04X' "$1")
    grep -q "^ *[0-9]*: 0100007F:$hex 00000000:0000 0A" /proc/net/tcp
}
for _ in $(seq 1 600); do
    if listening "$uart_port"; then break; fi
    sleep 0.1
done
listening "$uart_port" || {
    echo "error: QEMU does not listen on $uart_port:" >&2
    tail -n 20 "$work/firmware.log" >&2
    exit 1
}
cargo run -q -p freespace-host -- gateway --serial "tcp:127.0.0.1:$uart_port" \
    --site small-node --node-id board --mqtt "mqtt://127.0.0.1:$broker_port" \
    >"$work/gateway.log" 2>&1 || {
    echo "error: the gateway failed:" >&2
    cat "$work/gateway.log" >&2
    exit 1
}
if ! wait "$board"; then
    echo "error: the firmware failed:" >&2
    tail -n 20 "$work/firmware.log" >&2
    exit 1
fi
if ! wait "$sub"; then
    echo "error: the subscriber did not get $frames frames:" >&2
    tail -n 20 "$work/broker.log" >&2
    exit 1
fi
echo "firmware -> UART0 (QEMU tcp:$uart_port) -> freespace gateway -> mosquitto :$broker_port -> subscriber: $frames frames"
tail -n 3 "$work/gateway.log"
cargo run -q -p freespace-host -- check-frames firmware/data/expected.bin "$work/published.bin"
