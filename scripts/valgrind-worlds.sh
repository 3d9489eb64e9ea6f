#!/usr/bin/env bash
# Leak check of the ODE backend: builds crates/physics-ode/examples/create_drop_worlds (dev
# profile) and runs it under valgrind (memcheck): 1,000 worlds of a contact scene are created,
# stepped and dropped. Fails (exit 1) on any memory error or definitely/possibly lost block.
# Usage: scripts/valgrind-worlds.sh [count]   (make valgrind)
set -euo pipefail
cd "$(dirname "$0")/.."
command -v valgrind >/dev/null || {
    echo "valgrind not found: sudo apt-get install -y valgrind" >&2
    exit 1
}
cargo build -p physics-ode --example create_drop_worlds
bin="${CARGO_TARGET_DIR:-target}/debug/examples/create_drop_worlds"
valgrind --leak-check=full --error-exitcode=1 "$bin" "${1:-1000}"
