#!/usr/bin/env bash
# The fuzz targets beside the crates they test (cargo-fuzz, libFuzzer, nightly Rust; built
# with address sanitizer, debug assertions and overflow checks; the short runs in the dev
# profile, which builds in a quarter of the time, the long campaign optimized):
#   luts/fuzz: lut, lut_stack (raw bytes, and with each record's length and CRC rewritten)
#   core/fuzz: wire_decode, deframer, wire_round_trip, static_record
#   host/fuzz: site_toml, calibration_toml, opencv_storage, tsai_xml, recording_index
# Installs the nightly toolchain and cargo-fuzz when missing, writes the seed corpora
# (`cargo run -p freespace-tests --example fuzz_seeds`), then:
#   tests/fuzz.sh                  every target for a fixed number of runs (FUZZ_RUNS, 2000)
#   tests/fuzz.sh --long SECONDS   every core target (luts, core) for SECONDS each, or
#                                  `--long SECONDS all` for the host's too; prints the
#                                  executions per target
#   tests/fuzz.sh --runs N         the same campaign, each target for N executions
#                                  (`--runs N all` for the host's too)
# After SECONDS or N, a selection instead of `all`: crates (`luts`, `core`, `host`) or targets
# (`core/deframer`), so that a campaign can be split over processes:
#   tests/fuzz.sh --runs 10000000 core/wire_round_trip core/static_record
# The long campaign keeps inputs at most FUZZ_MAX_LEN bytes (16384: a LUT of several cameras
# and a few thousand cells; a larger input only repeats what a small one holds, and costs
# its CRC and checks on every execution).
# A finding stops the script with libFuzzer's report; the input is kept in
# <crate>/fuzz/artifacts/<target>/ (replay: `cd <crate> && cargo +nightly fuzz run --dev
# TARGET FILE`, or without `--dev` for a finding of the long campaign).
set -euo pipefail
cd "$(dirname "$0")/.."

mode=short
seconds=0
count=0
select=()
case "${1:-}" in
    --long)
        mode=long
        seconds=${2:?"--long needs a number of seconds per target"}
        select=("${@:3}")
        ;;
    --runs)
        mode=long
        count=${2:?"--runs needs a number of executions per target"}
        select=("${@:3}")
        ;;
    "") ;;
    *)
        echo "usage: tests/fuzz.sh [--long SECONDS | --runs N] [all | CRATE | CRATE/TARGET ...]" >&2
        exit 2
        ;;
esac
max_len=${FUZZ_MAX_LEN:-16384}
runs=${FUZZ_RUNS:-2000}

if ! cargo +nightly --version >/dev/null 2>&1; then
    echo "==> installing the nightly toolchain (cargo-fuzz needs it)"
    rustup toolchain install nightly --profile minimal
fi
if ! cargo fuzz --help >/dev/null 2>&1; then
    echo "==> installing cargo-fuzz"
    cargo install cargo-fuzz --locked
fi

cargo run -q -p freespace-tests --example fuzz_seeds -- .

# The fuzz builds go beside the main build, in one folder of their own (the sanitized std
# and the shared dependencies are built once for every fuzz crate).
fuzz_target_dir="$(cd "${CARGO_TARGET_DIR:-target}" 2>/dev/null && pwd || echo "$PWD/target")/fuzz"

targets() {
    case $1 in
        luts) echo lut lut_stack ;;
        core) echo wire_decode deframer wire_round_trip static_record ;;
        host) echo site_toml calibration_toml opencv_storage tsai_xml recording_index ;;
    esac
}

# The long campaign's default: the core targets (luts, core).
if [ "$mode" = long ] && [ ${#select[@]} -eq 0 ]; then select=(luts core); fi
if [ ${#select[@]} -eq 1 ] && [ "${select[0]}" = all ]; then select=(luts core host); fi
# Whether target $2 of crate $1 is selected (everything in the short mode).
selected() {
    [ ${#select[@]} -eq 0 ] && return 0
    local s
    for s in "${select[@]}"; do
        if [ "$s" = "$1" ] || [ "$s" = "$1/$2" ]; then return 0; fi
    done
    return 1
}
crates=""
for crate in luts core host; do
    for t in $(targets "$crate"); do
        if selected "$crate" "$t"; then
            crates="$crates $crate"
            break
        fi
    done
done
if [ -z "$crates" ]; then
    echo "error: no fuzz target matches ${select[*]} (crates: luts core host)" >&2
    exit 2
fi

profile=(--release)
if [ "$mode" = short ]; then profile=(--dev); fi

report=()
for crate in $crates; do
    echo "==> building the fuzz targets of $crate (${profile[*]})"
    (cd "$crate" && cargo +nightly fuzz build "${profile[@]}" --target-dir "$fuzz_target_dir")
    for t in $(targets "$crate"); do
        selected "$crate" "$t" || continue
        if [ "$mode" = short ]; then
            args=(-runs="$runs")
        elif [ "$count" -gt 0 ]; then
            args=(-runs="$count" -max_len="$max_len")
        else
            args=(-max_total_time="$seconds" -max_len="$max_len")
        fi
        log="$fuzz_target_dir/$crate-$t.log"
        echo "==> $crate/$t: ${args[*]}"
        started=$SECONDS
        if ! (cd "$crate" && cargo +nightly fuzz run "${profile[@]}" \
            --target-dir "$fuzz_target_dir" "$t" -- "${args[@]}" -print_final_stats=1) >"$log" 2>&1; then
            tail -n 40 "$log" >&2
            echo "error: $crate/$t found a failing input (log: $log)" >&2
            exit 1
        fi
        execs=$(sed -n 's/^stat::number_of_executed_units: *//p' "$log" | tail -n 1)
        took=$((SECONDS - started))
        report+=("$crate/$t: ${execs:-?} executions in ${took} s, no finding")
    done
done
echo "==> executions per target"
printf '  %s\n' "${report[@]}"
