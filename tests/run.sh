#!/usr/bin/env bash
# The project's test command (README): installs what the tests need and runs every test.
set -euo pipefail
cd "$(dirname "$0")/.."

# Rust: the model's unit and integration tests, and the scenario command end to end.
cargo test --workspace --locked
