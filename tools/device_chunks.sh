#!/usr/bin/env bash
# Repack the staged device payload (.device/a + .device/b, made by the workplace's stage.sh and
# tools/stage_kernel_cache.py) into chunks that each fit one device call's 64 MiB carry together
# with the working tree (tracked + untracked-not-ignored files travel with every call).
#
#   bash tools/device_chunks.sh            # writes .device/c1, .device/c2, ... and prints the calls
#
# On the device: one call per chunk, back to back (the machine keeps /tmp only while warm, ~30 s):
#   call i < last, carry [".device/cI"]:  mkdir -p /tmp/stash2 && cp .device/cI/* /tmp/stash2/
#   last call, carry [".device/cN"]:      cp .device/cN/* /tmp/stash2/ && mkdir -p /tmp/dev &&
#       cat /tmp/stash2/part.* | tar -xf - -C /tmp/dev && mkdir -p /tmp/stash &&
#       cp /tmp/dev/.device/a/* /tmp/stash/ && (cd /tmp/dev && bash .device/b/install.sh) &&
#       export PYTHONPATH=/tmp/site && <measurement>
# Left out (not needed by the backend's bench/profile): the stand-in model's warp kernel cache
# (tools/stage_kernel_cache.py's tarball covers every module a mission tick launches) and the
# pytest wheels (set KEEP_PYTEST=1 to keep them for `pytest -m gpu`).
set -euo pipefail
root=$(git rev-parse --show-toplevel)
cd "$root"
for d in .device/a .device/b; do
  test -d "$d" || { echo "device_chunks: expected $d (run the workplace's stage.sh first); found none" >&2; exit 2; }
done
limit=$((64 * 1024 * 1024))
tree=$(git ls-files -co --exclude-standard -z | xargs -0 stat -c %s | awk '{s+=$1} END {print s+0}')
margin=$((2 * 1024 * 1024))
chunk=$((limit - tree - margin))
if [ "$chunk" -le $((8 * 1024 * 1024)) ]; then
  echo "device_chunks: the working tree is $tree bytes; expected well under 64 MiB to leave room for a chunk" >&2
  exit 2
fi
excl=(--exclude='warp-kernelcache-1.19.0.tar.xz')
if [ "${KEEP_PYTEST:-0}" != 1 ]; then
  excl+=(--exclude='pytest-*' --exclude='pygments-*' --exclude='iniconfig-*' --exclude='pluggy-*' --exclude='packaging-*')
fi
rm -rf .device/c[0-9]* .device/.chunks
mkdir -p .device/.chunks
tar -cf - "${excl[@]}" .device/a .device/b | split -b "$chunk" -d - .device/.chunks/part.
i=1
for f in .device/.chunks/part.*; do
  mkdir -p ".device/c$i" && mv "$f" ".device/c$i/"
  i=$((i + 1))
done
rmdir .device/.chunks
echo "working tree $tree bytes; chunk limit $chunk bytes"
for d in .device/c*; do echo "$d: $(du -b "$d"/part.* | awk '{print $1}') bytes"; done
