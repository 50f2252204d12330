# Shared by every script: source it after setting PROGRAM.
# Exit codes as in every rrr binary: 0 success, 1 runtime failure, 2 bad input.

PROGRAM=${PROGRAM:-$(basename "$0")}

# Bad input (flags, files named on the command line): one line, exit 2.
die_usage() {
    echo "$PROGRAM: error: $*" >&2
    exit 2
}

# Something failed at run time: one line, exit 1.
die() {
    echo "$PROGRAM: error: $*" >&2
    exit 1
}

# need FLAG "$@": the flag's value is there and not empty.
need() {
    [[ $# -ge 2 && -n "$2" ]] || die_usage "$1: needs a value"
}

# BIN: the directory of the four binaries (and of the packages given as
# extra cargo arguments, e.g. -p rrr-bench), $RRR_BIN_DIR if set, else
# target/release, built first.
release_bins() {
    if [[ -n "${RRR_BIN_DIR:-}" ]]; then
        BIN="$RRR_BIN_DIR"
    else
        BIN="${CARGO_TARGET_DIR:-target}/release"
        cargo build --release --quiet -p rrr-plant-sim -p rrr-controller -p rrr-supervisor -p rrr-lab "$@" \
            || die "cargo build failed"
    fi
}
