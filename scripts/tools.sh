#!/usr/bin/env bash
# What the tests need beyond the Rust toolchain, into the per-machine cache:
#   scripts/tools.sh CACHE        (scripts/test.sh calls it; log in CACHE/tools.log)
# tmux (the live-view test) and chromium (the Foxglove live page's
# headless test) from apt; iceoryx2's own link tunnel (the
# interoperability test) built from crates.io into CACHE/iox2-tunnel-0.10.0;
# a venv with the iceoryx2 0.10.0 bindings from PyPI (the Python client's
# tests) in CACHE/venv-iceoryx2-0.10.0, and one with the reference MCAP
# reader, PyPI mcap 1.6.0 (the recovered recording's test), in
# CACHE/venv-mcap-1.6.0. Each is keyed by its version: a
# second clone on this machine builds none of them again.
set -euo pipefail
cd "$(dirname "$0")/.."
PROGRAM=tools.sh
source scripts/lib.sh
[[ $# == 1 ]] || die_usage "usage: scripts/tools.sh CACHE"
CACHE=$1
exec >>"$CACHE/tools.log" 2>&1

APT=()
command -v tmux >/dev/null || APT+=(tmux)
command -v chromium >/dev/null || APT+=(chromium)
if (( ${#APT[@]} )); then
    SUDO=()
    [[ $(id -u) == 0 ]] || SUDO=(sudo)
    { "${SUDO[@]}" apt-get update -qq \
        && "${SUDO[@]}" env DEBIAN_FRONTEND=noninteractive apt-get install -y -qq --no-install-recommends "${APT[@]}"; } \
        || die "cannot install ${APT[*]}"
fi
TUNNEL=$CACHE/iox2-tunnel-0.10.0
if [[ ! -x "$TUNNEL/bin/iox2-link-tunnel-zenoh" ]]; then
    # Optimised enough for a 1 kHz tunnel, at a fraction of opt-level 3's build time.
    env -u CARGO_TARGET_DIR -u RUSTC_WORKSPACE_WRAPPER -u CLIPPY_ARGS CARGO_PROFILE_RELEASE_OPT_LEVEL=1 \
        cargo install --quiet --locked iceoryx2-integrations-zenoh-link-tunnel-cli --version 0.10.0 --root "$TUNNEL.part" \
        && rm -rf "$TUNNEL" && mv "$TUNNEL.part" "$TUNNEL" \
        || die "cannot install iceoryx2-integrations-zenoh-link-tunnel-cli"
fi
# venv DIR PACKAGE==VERSION: a venv holding one PyPI package, made once.
venv() {
    local dir=$1 pkg=$2
    [[ -x "$dir/bin/python" ]] && return 0
    rm -rf "$dir.part"
    python3 -m venv "$dir.part" \
        && "$dir.part/bin/python" -m pip install --quiet --disable-pip-version-check "$pkg" \
        && mv "$dir.part" "$dir" \
        || die "cannot create a venv with $pkg (Debian: apt-get install python3-venv)"
}
venv "$CACHE/venv-iceoryx2-0.10.0" iceoryx2==0.10.0
venv "$CACHE/venv-mcap-1.6.0" mcap==1.6.0
