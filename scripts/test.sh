#!/usr/bin/env bash
# Set up (scripts/setup.sh) and run every test that runs without a GPU:
# Rust unit and integration tests, the stub check, and pytest (GPU and benchmark tests skip).
set -euo pipefail
cd "$(dirname "$0")/.."
bash scripts/setup.sh
source .venv/bin/activate
# Test-only extras: torch + rsl-rl + tensordict for the training smoke (CPU), ray for the sweep
# kill test. GUIDEFETCH_SKIP_TEST_EXTRAS=1 skips them (those tests then skip cleanly).
if [ "${GUIDEFETCH_SKIP_TEST_EXTRAS:-0}" != "1" ]; then
  python -m pip install -q torch "rsl-rl-lib==5.5.1" tensordict "ray==2.60.0"
fi
export RAY_USAGE_STATS_ENABLED=0
if command -v cargo-nextest >/dev/null 2>&1; then
  cargo nextest run --workspace --exclude guidefetch-bindings --no-fail-fast
else
  cargo test --workspace --exclude guidefetch-bindings
fi
cargo test --doc -p guidefetch-core
python -m pytest -q -m "not gpu and not bench" "$@"
