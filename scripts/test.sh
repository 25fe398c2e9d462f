#!/usr/bin/env bash
# Set up (scripts/setup.sh) and run every test that runs without a GPU:
# Rust unit and integration tests, the stub check, and pytest (GPU and benchmark tests skip).
set -euo pipefail
cd "$(dirname "$0")/.."
bash scripts/setup.sh
source .venv/bin/activate
if command -v cargo-nextest >/dev/null 2>&1; then
  cargo nextest run --workspace --exclude guidefetch-bindings --no-fail-fast
else
  cargo test --workspace --exclude guidefetch-bindings
fi
cargo test --doc -p guidefetch-core
python -m pytest -q -m "not gpu and not bench" "$@"
