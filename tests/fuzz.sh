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
which=all
count=0
case "${1:-}" in
    --long)
        mode=long
        seconds=${2:?"--long needs a number of seconds per target"}
        which=${3:-core}
        ;;
    --runs)
        mode=long
        count=${2:?"--runs needs a number of executions per target"}
        which=${3:-core}
        ;;
    "") ;;
    *)
        echo "usage: tests/fuzz.sh [--long SECONDS [all] | --runs N [all]]" >&2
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

crates="luts core host"
if [ "$mode" = long ] && [ "$which" != all ]; then
    crates="luts core"
fi

profile=(--release)
if [ "$mode" = short ]; then profile=(--dev); fi

report=()
for crate in $crates; do
    echo "==> building the fuzz targets of $crate (${profile[*]})"
    (cd "$crate" && cargo +nightly fuzz build "${profile[@]}" --target-dir "$fuzz_target_dir")
    for t in $(targets "$crate"); do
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
