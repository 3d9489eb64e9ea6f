#!/usr/bin/env bash
# Leak check of both physics backends: builds the {ode,bullet}_create_drop_worlds examples
# of crates/physics-ode and crates/physics-bullet (dev profile) and runs each under valgrind
# (memcheck): 1,000 worlds of physics::conformance::create_drop are created, stepped and dropped
# per engine. Fails (exit 1) on any memory error or definitely/possibly lost block.
# Usage: scripts/valgrind-worlds.sh [count]   (make valgrind)
set -euo pipefail
cd "$(dirname "$0")/.."
command -v valgrind >/dev/null || {
    echo "valgrind not found: sudo apt-get install -y valgrind" >&2
    exit 1
}
for engine in ode bullet; do
    cargo build -p "physics-$engine" --example "${engine}_create_drop_worlds"
    bin="${CARGO_TARGET_DIR:-target}/debug/examples/${engine}_create_drop_worlds"
    echo "== physics-$engine"
    valgrind --leak-check=full --error-exitcode=1 "$bin" "${1:-1000}"
done
