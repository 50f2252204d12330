#!/usr/bin/env bash
# Every test, on a fresh machine:  scripts/test.sh
# Installs what the tests need and the machine lacks (tmux, for the live-view
# test, through apt-get), checks the formatting and clippy, runs every test of the
# workspace, and checks that the criterion benches compile.
# Exit 1 if anything fails.
set -euo pipefail
cd "$(dirname "$0")/.."
PROGRAM=test.sh
source scripts/lib.sh

if ! command -v tmux >/dev/null 2>&1; then
    command -v apt-get >/dev/null 2>&1 || die "tmux is missing (the live-view test needs it) and there is no apt-get"
    SUDO=()
    [[ $(id -u) == 0 ]] || SUDO=(sudo)
    echo "$PROGRAM: installing tmux for the live-view test" >&2
    { "${SUDO[@]}" apt-get update -qq && "${SUDO[@]}" env DEBIAN_FRONTEND=noninteractive apt-get install -y -qq tmux; } >/dev/null \
        || die "cannot install tmux"
fi
# The interoperability test runs iceoryx2's own link tunnel (issue 13): built
# once into target/iox2-tunnel from crates.io.
TUNNEL=target/iox2-tunnel/bin/iox2-link-tunnel-zenoh
if [[ ! -x "$TUNNEL" ]]; then
    echo "$PROGRAM: installing iox2-link-tunnel-zenoh 0.10.0 for the interoperability test" >&2
    cargo install --quiet --locked iceoryx2-integrations-zenoh-link-tunnel-cli --version 0.10.0 --root target/iox2-tunnel \
        || die "cannot install iceoryx2-integrations-zenoh-link-tunnel-cli"
fi
# The Python client's tests (tests/tests/python.rs) run in a venv with the
# official iceoryx2 bindings, of the version of our iceoryx2 crate.
VENV=target/venv
if ! "$VENV/bin/python" -c 'import importlib.metadata as m, sys; sys.exit(m.version("iceoryx2") != "0.10.0")' 2>/dev/null; then
    echo "$PROGRAM: creating $VENV with iceoryx2 0.10.0 for the Python client's tests" >&2
    python3 -m venv "$VENV" || die "python3 -m venv $VENV failed (Debian/Ubuntu: apt-get install python3-venv)"
    "$VENV/bin/python" -m pip install --quiet --disable-pip-version-check iceoryx2==0.10.0 \
        || die "cannot pip install iceoryx2==0.10.0 into $VENV"
fi
cargo fmt --all -- --check || die "formatting differs from cargo fmt (run cargo fmt --all)"
cargo clippy --release --workspace --all-targets -- -D warnings || die "clippy reports warnings"
# The process-level tests launch every binary of the workspace (rrr-lab included),
# and cargo test builds only the binaries of the package under test: build them all first.
# All targets, not only --bins: the tests' and benches' dev-dependencies change
# the features of shared dependencies, and a --bins build would compile half the
# dependency graph a second time for cargo test (on a 2-vCPU CI machine, ~15 min).
# It also compiles the criterion benches (issue 6) under the release profile,
# where `cargo bench --no-run` would build the dependencies once more under the
# bench profile. Running them is a benchmark, not a test.
cargo build --release --workspace --all-targets || die "the workspace, its tests or its benches do not build"
cargo test --release --workspace --no-fail-fast || die "cargo test failed"
