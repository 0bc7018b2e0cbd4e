#!/usr/bin/env bash
# The project's one test command: installs what it needs, then checks formatting, lints,
# runs every test, and checks that the no_std crates build for the Cortex-M target.
set -euo pipefail
cd "$(dirname "$0")/.."

step() { printf '\n==> %s\n' "$*"; }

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

step "cargo fmt --check"
cargo fmt --all -- --check

step "cargo clippy (host workspace, all targets)"
cargo clippy --workspace --all-targets -- -D warnings

step "cargo test (workspace)"
cargo test --workspace

step "no_std crates build for $TARGET"
cargo build -p freespace-luts -p freespace-core --target "$TARGET"
cargo clippy -p freespace-luts -p freespace-core --target "$TARGET" -- -D warnings

step "all checks passed"
