#!/usr/bin/env bash
# Set up (scripts/setup.sh) and run the main job on the embedded defaults: the full paper
# reproduction (3 scenes x 30 seeds x {scripted, online} x {sequential, parallel} = 360 episodes)
# on the CPU fallback (C MuJoCo) with the embedded LLM, then the analysis tables.
# Extra arguments go to `guidefetch reproduce` (e.g. --seeds 2 for a quick look).
set -euo pipefail
cd "$(dirname "$0")/.."
bash scripts/setup.sh
source .venv/bin/activate
out=${GUIDEFETCH_OUT:-runs/paper-cpu}
# --protocol paper: the paper's online condition (prompt-only, the first request counts); pass
# --protocol constrained for schema-constrained plans with re-asks (README.md, "Online plans")
guidefetch reproduce --backend cpu --scenes home,supermarket,hospital --seeds 30 \
  --provenance scripted,online --protocol paper --out "$out" --resume "$@"
guidefetch analyze "$out"
