#!/usr/bin/env bash
# Runs every cargo-fuzz target in fuzz/fuzz_targets for FUZZ_SECONDS seconds each (default 30),
# starting from the hand-written seeds in fuzz/seeds/<target>/ plus whatever corpus earlier runs
# left in fuzz/corpus/<target>/ (git-ignored). Exits non-zero if any target finds a crash; the
# crashing inputs are in fuzz/artifacts/<target>/.
#
# Needs `cargo install cargo-fuzz`. cargo-fuzz wants nightly-only flags (sanitizers); on a stable
# toolchain RUSTC_BOOTSTRAP=1 unlocks them.
#
# Environment:
#   FUZZ_SECONDS    seconds per target (default 30)
#   FUZZ_TARGETS    space-separated subset of targets (default: all in fuzz_targets/)
#   FUZZ_SANITIZER  address (default) | none | ...   (cargo fuzz --sanitizer)
#   FUZZ_MAX_LEN    largest input in bytes (default 8192)
set -uo pipefail

cd "$(dirname "$0")"
export RUSTC_BOOTSTRAP=1
seconds="${FUZZ_SECONDS:-30}"
sanitizer="${FUZZ_SANITIZER:-address}"
max_len="${FUZZ_MAX_LEN:-8192}"

if ! command -v cargo-fuzz >/dev/null 2>&1; then
    echo "run.sh: cargo-fuzz not found; install it with 'cargo install cargo-fuzz'" >&2
    exit 2
fi

if [[ -n "${FUZZ_TARGETS:-}" ]]; then
    read -r -a targets <<<"$FUZZ_TARGETS"
else
    targets=()
    for f in fuzz_targets/*.rs; do
        targets+=("$(basename "$f" .rs)")
    done
fi

# Build everything once up front so a compile error is reported as such.
cargo fuzz build --sanitizer "$sanitizer" || { echo "run.sh: build failed" >&2; exit 2; }

failed=()
for t in "${targets[@]}"; do
    mkdir -p "corpus/$t" "seeds/$t"
    echo "=== fuzz target $t: ${seconds}s ==="
    if ! cargo fuzz run --sanitizer "$sanitizer" "$t" "corpus/$t" "seeds/$t" -- \
        -max_total_time="$seconds" -max_len="$max_len" -dict=json.dict -print_final_stats=1; then
        failed+=("$t")
        echo "run.sh: target $t FAILED; see fuzz/artifacts/$t/" >&2
    fi
done

if ((${#failed[@]})); then
    echo "run.sh: crashes found in: ${failed[*]}" >&2
    exit 1
fi
echo "run.sh: all ${#targets[@]} targets ran ${seconds}s without a crash"
