#!/usr/bin/env bash
# Regenerate the reference run shown in README.md: the 180 scripted episodes (3 scenes x 30 seeds
# x 2 schedules) on the CPU fallback, its tables, records and figures. Writes the run to
# runs/reference (GUIDEFETCH_OUT chooses another; an existing run is resumed), then copies the
# tables and the compressed records to docs/results/scripted_cpu/ and the README's figures to
# docs/figures/. Needs the project set up (scripts/setup.sh).
set -euo pipefail
cd "$(dirname "$0")/.."
source .venv/bin/activate
out=${GUIDEFETCH_OUT:-runs/reference}
guidefetch reproduce --backend cpu --scenes home,supermarket,hospital --seeds 30 --provenance scripted \
  --out "$out" --resume "$@"
guidefetch analyze "$out" --out "$out/tables" > /dev/null
res=docs/results/scripted_cpu
mkdir -p "$res" docs/figures
for t in table1_success table2_makespan_scripted table3_lift discordance failure_taxonomy paper_classes \
         seed_spread trajectory; do
  cp "$out/tables/$t.md" "$out/tables/$t.csv" "$res/"
done
xz -9 -c "$out/records.jsonl" > "$res/records.jsonl.xz"
for f in layout_home layout_supermarket layout_hospital timelines_scripted hold_traces failures \
         makespan_pairs_scripted; do
  cp "$out/tables/figures/$f.png" docs/figures/
done
cp "$out"/tables/figures/outcome_*.png docs/figures/ 2>/dev/null || echo "no outcome stills (no offscreen renderer)"
echo "reference run: $out; tables and records: $res; figures: docs/figures"
