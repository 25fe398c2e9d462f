#!/usr/bin/env python3
"""Install pip requirements with the smallest peak disk footprint.

A plain ``pip install torch ...`` downloads every wheel of the resolution (torch and its CUDA
libraries are ~3 GB compressed) into a temporary folder, keeps them all there while it unpacks
(~5 GB more), and with the default cache on also keeps a third copy in ~/.cache/pip. On a machine
with a few GB free that fails with ENOSPC. This helper asks pip for the resolution first
(``--dry-run --report``), then installs the large wheels one per pip call and the rest in one
call, all with ``--no-deps`` and no cache, so the peak is "what is installed so far + one wheel".
A final plain ``pip install`` of the requirements checks that the result is consistent (it
downloads nothing when the resolution was installed).

Usage: pip_lowdisk.py [--optional LABEL] [--skip NAME]... REQUIREMENT [REQUIREMENT ...]

``--skip NAME`` leaves a distribution of the resolution out (torch's triton, 1 GB, which only
torch.compile uses); the consistency check is then ``pip check``, which may report only the
skipped names as missing.

With ``--optional LABEL`` a failure (e.g. no space left) is not fatal: every distribution this
call added is removed again (one it upgraded stays at the new version), a line
``SKIPPED test extras LABEL: <reason>`` is printed, and the exit status is 0, so the tests that
need those packages skip (pytest.importorskip) instead of the whole run failing. Set
GUIDEFETCH_REQUIRE_TEST_EXTRAS=1 to make such a failure fatal.
"""
from __future__ import annotations

import json
import os
import shutil
import subprocess
import sys
import tempfile

# Wheels of a few hundred MB or more each get their own pip call.
LARGE_PREFIXES = ("torch", "triton", "nvidia-", "cuda-", "warp-lang")


def _pip(args: list[str]) -> None:
    env = dict(os.environ, PIP_NO_CACHE_DIR="1")
    subprocess.run([sys.executable, "-m", "pip", *args], check=True, env=env)


def _resolution(reqs: list[str]) -> list[str]:
    """`name==version` of every distribution pip would install or change for `reqs`."""
    with tempfile.TemporaryDirectory() as tmp:
        report = os.path.join(tmp, "report.json")
        _pip(["install", "-q", "--dry-run", "--report", report, *reqs])
        with open(report) as f:
            items = json.load(f)["install"]
    return [f"{it['metadata']['name']}=={it['metadata']['version']}" for it in items]


def _norm(name: str) -> str:
    return name.split("==")[0].lower().replace("_", "-")


def _installed() -> set[str]:
    from importlib.metadata import distributions

    return {_norm(d.metadata["Name"] or "") for d in distributions()}


def _free_gb() -> float:
    return shutil.disk_usage(sys.prefix).free / 2**30


def _check_only_skipped_missing(skip: set[str]) -> None:
    r = subprocess.run([sys.executable, "-m", "pip", "check"], capture_output=True, text=True)
    bad = [ln for ln in r.stdout.splitlines()
           if ln.strip() and not ln.startswith("No broken") and not any(f"requires {s}," in ln.lower() for s in skip)]
    if bad:
        raise RuntimeError("pip check: expected only the skipped " + ", ".join(sorted(skip)) + " missing; found: "
                      + "; ".join(bad))


def install(reqs: list[str], new: list[str], skip: set[str] | None = None) -> None:
    """Install `reqs` without the distributions in `skip`; appends to `new` each distribution
    that was not installed before."""
    skip = skip or set()
    before = _installed()
    todo = [p for p in _resolution(reqs) if _norm(p) not in skip]
    large = [p for p in todo if p.lower().startswith(LARGE_PREFIXES)]
    small = [p for p in todo if p not in large]
    print(f"pip_lowdisk: {len(todo)} to install ({len(large)} large, one pip call each); "
          f"{_free_gb():.1f} GB free", flush=True)
    for batch in [[p] for p in large] + ([small] if small else []):
        new.extend(p for p in batch if _norm(p) not in before)
        _pip(["install", "-q", "--no-deps", *batch])
    if skip:
        _check_only_skipped_missing(skip)
    else:
        _pip(["install", "-q", *reqs])  # consistency check; downloads nothing when complete


def main(argv: list[str]) -> int:
    label, skip = None, set()
    while argv[:1] in (["--optional"], ["--skip"]):
        if argv[0] == "--optional":
            label = argv[1]
        else:
            skip.add(_norm(argv[1]))
        argv = argv[2:]
    if not argv:
        print(__doc__, file=sys.stderr)
        return 2
    new: list[str] = []
    try:
        install(argv, new, skip)
    except (subprocess.CalledProcessError, OSError, RuntimeError) as e:
        if label is None or os.environ.get("GUIDEFETCH_REQUIRE_TEST_EXTRAS") == "1":
            print(f"pip_lowdisk: error: pip install {' '.join(argv)} failed ({e})", file=sys.stderr)
            return 1
        if new:  # roll back what this call added, so the disk it took is free for the tests
            subprocess.run([sys.executable, "-m", "pip", "uninstall", "-q", "-y",
                            *[p.split("==")[0] for p in new]])
        print(f"SKIPPED test extras {label}: pip install {' '.join(argv)} failed ({e}); "
              f"{_free_gb():.1f} GB free after rollback. The tests that need them skip.",
              flush=True)
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
