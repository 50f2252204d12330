#!/usr/bin/env bash
# Every test (what CI runs):  scripts/test.sh
# The quick tier:             scripts/test.sh --quick
#   formatting, clippy as the workspace builds, the unit tests, the CLI
#   checks and one lockstep trio (see tests/tests/main.rs).
# Tools from the registries (tmux, chromium, iceoryx2's link tunnel, the Python
# bindings' venv) and the dependencies' build outputs live in a per-machine
# cache, $RRR_CACHE (default ~/.cache/rrr); the workspace builds fresh.
# Exit 1 if anything fails, 2 on a bad flag.
set -euo pipefail
cd "$(dirname "$0")/.."
PROGRAM=test.sh
source scripts/lib.sh

QUICK=0
case "${1:-}" in
    --quick) QUICK=1 ;;
    "") ;;
    -h|--help) sed -n '2,9p' "$0"; exit 0 ;;
    *) die_usage "unknown argument '$1' (see --help)" ;;
esac
export RRR_CACHE=${RRR_CACHE:-${XDG_CACHE_HOME:-${HOME:-/tmp}/.cache}/rrr}
CACHE=$RRR_CACHE
export CARGO_TARGET_DIR=${CARGO_TARGET_DIR:-$CACHE/target}
# The suite's profile (Cargo.toml); every script a test runs takes its binaries.
export RRR_BIN_DIR=$CARGO_TARGET_DIR/ci
mkdir -p "$CACHE" || die "cannot create the cache $CACHE"
# clippy-driver compiles the workspace's own crates, lints and all: one
# build serves clippy, the binaries and the tests (no second, check-only
# pass over every dependency).
export RUSTC_WORKSPACE_WRAPPER=$(command -v "${RUSTC_WORKSPACE_WRAPPER:-clippy-driver}" || true) \
    CLIPPY_ARGS=-D__CLIPPY_HACKERY__warnings__CLIPPY_HACKERY__
[[ -x "$RUSTC_WORKSPACE_WRAPPER" ]] || die "clippy-driver is missing (rustup component add clippy)"
# phase NAME: how long the phase that just ended took (the CI log's budget).
phase() { echo "$PROGRAM: $1: $((SECONDS - T0)) s" >&2; T0=$SECONDS; }
T0=$SECONDS
cargo fmt --all -- --check || die "formatting differs from cargo fmt (run cargo fmt --all)"

if [[ $QUICK == 1 ]]; then
    cargo build --profile ci --workspace --lib --bins --tests || die "the workspace or its tests do not build (or clippy warns)"
    cargo test --profile ci --workspace --lib --no-fail-fast || die "a unit test failed"
    exec cargo test --profile ci --workspace --test process -- config:: plant_cli:: controller_cli:: monitor:: trio::quick_
fi

scripts/tools.sh "$CACHE" & TOOLS=$!
# All targets: the criterion benches compile too
# (running them is a benchmark, not a test), with the features of one build.
cargo build --profile ci --workspace --all-targets || die "the workspace, its tests or its benches do not build (or clippy warns)"
phase "build (clippy included)"
wait "$TOOLS" || die "installing the tests' tools failed (see $CACHE/tools.log)"
phase "the tools, after the build"
cargo test --profile ci --workspace --no-fail-fast || die "cargo test failed"
phase "tests"
