"""Kill-and-resume (issue 9, acceptance 2): ``guidefetch reproduce`` is SIGKILLed at seeded random
points and resumed with ``--resume`` until it completes; the final records must equal an
uninterrupted run's: 0 lost, 0 duplicated (scene, seed, provenance, schedule) rows, every record
passing ``_core.check_record``, identical verdicts.

Kill points: one before the first record appears, then up to three shortly after a run's first new
record (so kills land between the appends of episodes that end on the same tick). After the second
kill half a record line is appended to ``records.jsonl`` (what a crash inside ``write`` leaves), and
the next resume must report and cut it.

``GUIDEFETCH_RESUME_SEEDS`` (default 3: 6 episodes) and ``GUIDEFETCH_RESUME_RNG`` (default 9) pick
the batch and the kill schedule.
"""
from __future__ import annotations

import json
import os
import random
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

from guidefetch import _core

SEEDS = int(os.environ.get("GUIDEFETCH_RESUME_SEEDS", "3"))
RNG_SEED = int(os.environ.get("GUIDEFETCH_RESUME_RNG", "9"))
KILLS_AFTER_RECORD = 3
RUN_TIMEOUT_S = 300.0          # one reproduce invocation; generous for a loaded 2-core box
POLL_S = 0.02
VERDICT_FIELDS = ("success", "first_failed_gate", "failed_checks", "terminal", "makespan_s", "sim_time_s",
                  "actions", "lift", "paths_m", "segments_m", "perturbation", "plan")
KEY = ("scene", "seed", "provenance", "schedule")


def _cmd(out: Path, resume: bool) -> list[str]:
    return [sys.executable, "-m", "guidefetch.cli", "reproduce", "--backend", "cpu", "--scenes", "home",
            "--seeds", str(SEEDS), "--provenance", "scripted", "--out", str(out), "--no-progress", "--json",
            *(["--resume"] if resume else [])]


def _lines(path: Path) -> int:
    try:
        return path.read_bytes().count(b"\n")
    except FileNotFoundError:
        return 0


def _start(out: Path, resume: bool, log: Path) -> subprocess.Popen:
    """stderr to ``log``, stdout (the --json summary, or the error object) to ``log`` + ``.out``."""
    with open(log, "wb") as err, open(str(log) + ".out", "wb") as std:
        return subprocess.Popen(_cmd(out, resume), stdout=std, stderr=err, start_new_session=True,
                                env=os.environ | {"PYTHONUNBUFFERED": "1"})


def _output(log: Path) -> str:
    return (Path(str(log) + ".out").read_text() + log.read_text())[-3000:]


def _kill(p: subprocess.Popen) -> None:
    os.killpg(p.pid, signal.SIGKILL)
    p.wait(timeout=30)


def _complete_lines_parse(path: Path) -> list[dict]:
    """Every newline-terminated line of records.jsonl is a record (only an unterminated tail may be torn)."""
    if not path.exists():
        return []
    data = path.read_bytes()
    body = data[: data.rfind(b"\n") + 1]
    return [json.loads(line) for line in body.splitlines()]


def _verdicts(records: list[dict]) -> dict[tuple, dict]:
    return {tuple(r[k] for k in KEY): {f: r[f] for f in VERDICT_FIELDS} for r in records}


@pytest.mark.slow
def test_sigkill_at_random_points_and_resume_loses_and_duplicates_nothing(tmp_path):
    rng = random.Random(RNG_SEED)
    n_episodes = SEEDS * 2

    # uninterrupted reference, timed to place the "before the first record" kill
    ref = tmp_path / "ref"
    t0 = time.monotonic()
    p = _start(ref, False, tmp_path / "ref.log")
    t_first = None
    while p.poll() is None:
        if t_first is None and _lines(ref / "records.jsonl"):
            t_first = time.monotonic() - t0
        time.sleep(POLL_S)
        assert time.monotonic() - t0 < RUN_TIMEOUT_S, "reference run took too long"
    t_ref = time.monotonic() - t0
    assert p.returncode == 0, _output(tmp_path / "ref.log")
    ref_records = _complete_lines_parse(ref / "records.jsonl")
    assert len(ref_records) == n_episodes and t_first is not None

    out = tmp_path / "killed"
    kills: list[str] = []
    torn_injected = False
    invocations = 0
    repaired_seen = False
    while True:
        resume = invocations > 0
        log = tmp_path / f"run{invocations}.log"
        before = _lines(out / "records.jsonl")
        start = time.monotonic()
        p = _start(out, resume, log)
        invocations += 1
        assert invocations <= 12, f"did not complete after {invocations - 1} resumes; kills {kills}"
        action = None
        if not kills:
            # before the first record: in the first 10..60 % of the reference's lead time (margin
            # for a resumed run that happens to be faster than the reference)
            deadline = start + rng.uniform(0.1, 0.6) * t_first
            while p.poll() is None and time.monotonic() < deadline:
                time.sleep(POLL_S)
            if p.poll() is None:
                action = f"kill@{time.monotonic() - start:.1f}s/{_lines(out / 'records.jsonl') - before}new"
                _kill(p)
        elif len(kills) <= KILLS_AFTER_RECORD:
            # shortly after this run's first new record (between the appends of one tick's episodes)
            while p.poll() is None and _lines(out / "records.jsonl") == before:
                time.sleep(POLL_S / 4)
                assert time.monotonic() - start < RUN_TIMEOUT_S
            if p.poll() is None:
                time.sleep(rng.choice([0.0, 0.0, rng.uniform(0.0, 0.3)]))
                if p.poll() is None:
                    action = f"kill@{time.monotonic() - start:.1f}s/{_lines(out / 'records.jsonl') - before}new"
                    _kill(p)
        if action is None:
            rc = p.wait(timeout=RUN_TIMEOUT_S)
            repaired_seen |= "repaired a torn last line" in log.read_text()
            assert rc == 0, _output(log)
            summary = json.loads(Path(str(log) + ".out").read_text())
            assert summary["records"] == n_episodes, summary
            break
        kills.append(action)
        # what is on disk after a SIGKILL: complete lines are records, only a tail may be torn
        partial = _complete_lines_parse(out / "records.jsonl")
        assert len({tuple(r[k] for k in KEY) for r in partial}) == len(partial), "duplicate after a kill"
        if len(kills) == 2 and partial:
            last = json.dumps(partial[-1], separators=(",", ":"))
            with open(out / "records.jsonl", "ab") as f:
                f.write(last[: len(last) // 2].encode())  # a torn line repeating a done key
            torn_injected = True
        if resume:
            repaired_seen |= "repaired a torn last line" in log.read_text()

    final = out / "records.jsonl"
    data = final.read_bytes()
    assert data.endswith(b"\n")
    records = [json.loads(line) for line in data.splitlines()]
    keys = [tuple(r[k] for k in KEY) for r in records]
    expected = {(("home", s, "scripted", sh)) for s in range(SEEDS) for sh in ("sequential", "parallel")}
    lost = expected - set(keys)
    duplicated = len(keys) - len(set(keys))
    print(f"\nkill-and-resume: {len(kills)} kills {kills}, {invocations} invocations, "
          f"lost {len(lost)}, duplicated {duplicated}, reference {t_ref:.0f} s (first record {t_first:.0f} s)")
    assert not lost and duplicated == 0 and set(keys) == expected
    for r in records:
        assert json.loads(_core.check_record(json.dumps(r))) == r, r["episode_id"]
    assert kills and kills[0].endswith("/0new"), f"first kill was not before a record: {kills}"
    assert len(kills) >= 3, f"too few kills landed ({kills}); the runs finished before the kill points"
    assert torn_injected and repaired_seen, "the injected torn line was not reported as repaired"
    assert _verdicts(records) == _verdicts(ref_records)
    man = json.loads((out / "manifest.json").read_text())
    assert len(man["episodes"]) == n_episodes and not (out / "manifest.json.tmp").exists()
