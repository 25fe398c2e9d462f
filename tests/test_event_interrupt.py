"""An interrupted run keeps its finished work (issue 29, acceptance 1).

A 60-episode CPU run, in jump stepping (the default; its window groups are an eighth of the batch)
and in event stepping (whose groups form as worlds reach their windows), runs uninterrupted while
the test watches its records land: at 70 % of its time (from its manifest to its end) at least
half must be written, so an interrupt then keeps them. A second run of the same episodes gets
SIGINT once half have landed: it exits 130, says so, and keeps them unchanged;
``--resume`` finishes the rest, and the records then equal the uninterrupted
run's apart from ``timings`` and ``code_version``. Before the windows were grouped
(``stepping.EventSchedule``) every record of a batch landed in its last moments, and such an
interrupt kept almost nothing.
"""
from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

RUN_TIMEOUT_S = 600.0          # one reproduce invocation; generous for a loaded 2-core box
AT = 0.7                       # the interrupt, as a fraction of the uninterrupted wall time
EPISODES = 60                  # 3 scenes x 10 seeds x 2 schedules


def _cmd(out: Path, stepping: str, resume: bool = False, scenes: str = "home,supermarket,hospital",
         seeds: str = "10") -> list[str]:
    return [sys.executable, "-m", "guidefetch.cli", "reproduce", "--backend", "cpu",
            "--scenes", scenes, "--seeds", seeds, "--provenance", "scripted", "--stepping", stepping,
            "--out", str(out), "--no-progress", *(["--resume"] if resume else [])]


def _start(out: Path, log: Path, stepping: str, resume: bool = False) -> subprocess.Popen:
    with open(log, "wb") as f:
        return subprocess.Popen(_cmd(out, stepping, resume), stdout=f, stderr=subprocess.STDOUT,
                                env=os.environ | {"PYTHONUNBUFFERED": "1"})


def _finish(proc: subprocess.Popen, log: Path, expect: int = 0) -> None:
    rc = proc.wait(RUN_TIMEOUT_S)
    assert rc == expect, f"rc {rc}, expected {expect}:\n{log.read_text()[-3000:]}"
    assert "Traceback" not in log.read_text(), log.read_text()[-3000:]


def _started(out: Path, proc: subprocess.Popen) -> float:
    """The moment the run's manifest appears (``monotonic``): planning and simulation start then,
    after the interpreter's start and the imports."""
    while not (out / "manifest.json").exists():
        assert proc.poll() is None, "the run ended before it wrote its manifest"
        time.sleep(0.005)
    return time.monotonic()


def _count(out: Path) -> int:
    path = out / "records.jsonl"
    return path.read_bytes().count(b"\n") if path.exists() else 0


def _records(out: Path) -> list[dict]:
    path = out / "records.jsonl"
    return [json.loads(line) for line in path.read_text().splitlines() if line.strip()] if path.exists() else []


def _by_id(recs: list[dict]) -> dict[str, dict]:
    return {r["episode_id"]: {k: v for k, v in r.items() if k not in ("timings", "code_version")} for r in recs}


@pytest.mark.slow
@pytest.mark.parametrize("stepping", ["jump", "event"])     # the CPU default, and warp's
def test_sigint_at_70_percent_keeps_half_and_resume_finishes_equal_records(tmp_path, stepping):
    # a warm-up run first, so that the timed run and the interrupted one both start warm (a fresh
    # clone's first run also compiles the package's bytecode, which would stretch the timed run
    # and put the interrupt after the second run's last episode)
    subprocess.run(_cmd(tmp_path / "warm", stepping, scenes="home", seeds="1"), check=True, capture_output=True,
                   timeout=RUN_TIMEOUT_S)
    # When records land is measured on one uninterrupted run's own timeline (from its manifest to
    # its end): an interrupt at 70 % of it must find at least half of them written. Comparing with
    # a second run's clock instead fails by chance on a shared box, where one run's wall time and
    # the next's differ by tens of percent.
    proc = _start(tmp_path / "whole", tmp_path / "whole.log", stepping)
    t0 = _started(tmp_path / "whole", proc)
    landed = []                                 # (seconds since the manifest, records written)
    while proc.poll() is None:
        landed.append((time.monotonic() - t0, _count(tmp_path / "whole")))
        time.sleep(0.005)
    _finish(proc, tmp_path / "whole.log")
    wall = time.monotonic() - t0
    whole = _records(tmp_path / "whole")
    assert len(whole) == EPISODES
    at = max([n for t, n in landed if t <= AT * wall], default=0)
    assert at >= EPISODES // 2, f"{at} of {EPISODES} written at {AT:.0%} of {wall:.1f} s"

    # an actual interrupt, once half have landed: what was written is kept, the run says so and
    # exits 130, and a resume finishes with records equal to the uninterrupted run's
    proc = _start(tmp_path / "cut", tmp_path / "cut.log", stepping)
    _started(tmp_path / "cut", proc)
    while _count(tmp_path / "cut") < EPISODES // 2 and proc.poll() is None:
        time.sleep(0.005)
    assert proc.poll() is None, "the run ended before half of its records landed"
    proc.send_signal(signal.SIGINT)
    _finish(proc, tmp_path / "cut.log", expect=130)
    kept = _records(tmp_path / "cut")
    assert "completed episodes are kept" in (tmp_path / "cut.log").read_text()
    assert EPISODES // 2 <= len(kept) < EPISODES, f"{len(kept)} of {EPISODES} kept"
    assert all(_by_id([r])[r["episode_id"]] == _by_id(whole)[r["episode_id"]] for r in kept)

    proc = _start(tmp_path / "cut", tmp_path / "resume.log", stepping, resume=True)
    _finish(proc, tmp_path / "resume.log")
    resumed = _records(tmp_path / "cut")
    assert len(resumed) == EPISODES, "a lost or duplicated record"
    a, b = _by_id(resumed), _by_id(whole)
    assert sorted(a) == sorted(b)
    assert [k for k in a if a[k] != b[k]] == []
