#!/usr/bin/env bash
# The seventh session's device measurement (issue 7), one call, in priority order; every step
# writes under OUT as it goes, so a cut-off call keeps what finished:
#   1. profile, iteration cap 3 (the constants): the whole 360-world mission with the in-situ tick
#      attribution every 250 ticks (python/guidefetch/sim/warp_attribution.py)
#   2. cross-backend report on the current code: 3 scenes x 30 seeds x 2 schedules (180 episodes)
#   3. profile, Newton cap 2 (the same mission and attribution)
#   4. cross-backend with cap 2 on warp, against step 2's cpu records
#
#   OUT=/path bash benchmarks/attribution_run.sh     (on the device, PYTHONPATH set by install.sh)
set -uo pipefail
out=${OUT:?set OUT}
nvidia-smi --query-gpu=name,driver_version,memory.total --format=csv,noheader | tee "$out/gpu.txt"
git rev-parse --short HEAD > "$out/commit.txt" 2>/dev/null || true
t() { echo "== $1 $(date +%T)"; }
t profile-base
python3 benchmarks/profile_warp.py --out "$out/prof_base" --worlds 360 --variants base --attr-every 250 \
  --kernel-ticks "" 2>&1 | grep -v "^Module\|took" | tail -4
t xb-base
python3 tools/cross_backend.py --scenes home,supermarket,hospital --seeds 30 --schedules sequential,parallel \
  --out "$out/xb" --threads "$(nproc)" 2>&1 | grep -v "^Module\|took" | tail -12
t profile-iter2
python3 benchmarks/profile_warp.py --out "$out/prof_iter2" --worlds 360 --variants "iter=2" --attr-every 250 \
  --kernel-ticks "" 2>&1 | grep -v "^Module\|took" | tail -4
t xb-iter2
mkdir -p "$out/xb2" && cp -r "$out/xb/cpu" "$out/xb2/"
GUIDEFETCH_WARP_SOLVER_ITERATIONS=2 python3 tools/cross_backend.py --scenes home,supermarket,hospital --seeds 30 \
  --schedules sequential,parallel --out "$out/xb2" --backends warp 2>&1 | grep -v "^Module\|took" | tail -12
t done
