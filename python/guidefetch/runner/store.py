"""Run directories: the episode list, crash-safe record storage, manifests and resume.

A run lives in ``runs/NAME/``:

- ``manifest.json`` — code version, configuration, episode list; written temp → fsync → rename.
- ``records.jsonl`` — one run record per finished episode, appended and fsynced line by line, so a
  crash can at worst tear the last line; a torn last line is detected and cut off before the next
  append (and reported), never silently parsed.

Episodes are keyed by ``(scene, seed, provenance, schedule)``, where an episode of the requested
schedule ``auto`` has the key schedule ``auto`` whatever schedule it chose (:func:`record_key`: its
record's ``schedule`` is the chosen one, its ``schedule_choice`` says it was requested as ``auto``);
``--resume`` skips keys already in
``records.jsonl``, so an interrupted run continues with no lost and no duplicated episode. A run
holds the scripted plans and at most one other plan source (its configuration is checked on
resume), so within a run the key names one episode per plan source; a custom planner's episodes
are ``online`` episodes whose id names the planner's label (``home-s00-mine-parallel``).
"""
from __future__ import annotations

import dataclasses
import json
import math
import os
import subprocess
import sys
import warnings
from collections.abc import Iterable, Iterator
from pathlib import Path
from typing import IO, Any

from guidefetch.errors import ConfigError, RecordError
from guidefetch.vocab import AUTO, PROVENANCES, SCHEDULE_REQUESTS


class TornRecordWarning(UserWarning):
    """The last line of a records file is incomplete (a crash mid-write); it was skipped."""


def read_json_lines(path: Path, skipped: list[str] | None = None, *, torn_last: str = "skip",
                    hint: str = "") -> list[tuple[int, Any]]:
    """(line number, parsed JSON) of every line of a records file. An invalid line is a
    :class:`RecordError`, except a torn last line (no newline, not valid JSON: an interrupted
    append), which is skipped with a :class:`TornRecordWarning` and noted in ``skipped`` (with
    ``torn_last="error"`` it is an error too: the record store reads before it repairs). ``hint``
    ends the error message (what to do about it). The one reader of record files."""
    text = path.read_text(encoding="utf-8")
    lines = text.split("\n")
    # a final "\n" leaves one empty trailing element; without it the last line is unterminated
    terminated = lines[-1] == ""
    if terminated:
        lines = lines[:-1]
    out = []
    for i, raw in enumerate(lines, start=1):
        where = f"{path}:{i}"
        try:
            if not raw.strip():
                raise ValueError("empty line")
            out.append((i, json.loads(raw)))
        except ValueError as e:
            if i == len(lines) and not terminated and torn_last == "skip":
                msg = f"{where}: torn last line (no newline, not valid JSON: {e}); skipped"
                warnings.warn(msg, TornRecordWarning, stacklevel=4)
                if skipped is not None:
                    skipped.append(msg)
                continue
            raise RecordError(f"{where}: not a JSON record: expected one JSON record per line, found invalid JSON "
                              f"({e}){hint}",
                              [{"rule": "record.json", "message": f"{where}: {e}"}]) from None
    return out


@dataclasses.dataclass(frozen=True, order=True)
class Episode:
    """One simulator execution: the paper's matched key (scene, seed, provenance, schedule).

    ``planner``: the label of the custom planner that plans an ``online`` episode (None for the
    scripted plans and the built-in LLM); the episode id names it in the provenance's place."""

    scene: str
    seed: int
    provenance: str
    schedule: str
    planner: str | None = None

    @property
    def source(self) -> str:
        """The plan source: ``scripted``, ``online`` (the built-in LLM) or the custom planner's label."""
        return self.planner if self.planner is not None and self.provenance == "online" else self.provenance

    @property
    def id(self) -> str:
        return f"{self.scene}-s{self.seed:02d}-{self.source}-{self.schedule}"

    @property
    def key(self) -> tuple[str, int, str, str]:
        return (self.scene, self.seed, self.provenance, self.schedule)

    def with_planner(self, label: str | None) -> Episode:
        """This episode planned by the custom planner ``label`` (an ``online`` episode), or as is."""
        return dataclasses.replace(self, planner=label) if self.provenance == "online" else self

    def to_json(self) -> dict:
        out = {"scene": self.scene, "seed": self.seed, "provenance": self.provenance, "schedule": self.schedule}
        if self.source != self.provenance:
            out["planner"] = self.planner
        return out | {"episode_id": self.id}


def record_key(rec: dict) -> tuple:
    """The episode key ``(scene, seed, provenance, schedule)`` of a stored record: its schedule is
    ``auto`` for an episode run with the schedule ``auto`` (its record holds ``schedule_choice``),
    else the record's ``schedule``."""
    sched = AUTO if rec.get("schedule_choice") is not None else rec["schedule"]
    return (rec["scene"], rec["seed"], rec["provenance"], sched)


def _split(value: str | Iterable[str], allowed: tuple[str, ...], what: str) -> list[str]:
    items = [v.strip() for v in value.split(",")] if isinstance(value, str) else [str(v).strip() for v in value]
    items = [v for v in items if v]
    bad = [v for v in items if v not in allowed]
    if bad or not items:
        hint = " (scenes from files: --scene-file, guidefetch.Scene.from_files)" if what == "--scenes" else ""
        raise ConfigError(f"{what}: expected a comma-separated subset of {', '.join(allowed)}; found {value!r}{hint}")
    return list(dict.fromkeys(items))


#: the largest seed: records and the analysis frames hold seeds as signed 64-bit integers
MAX_SEED = 2**63 - 1
#: the most seeds one episode set takes (the paper runs 30; a million is far past any study, and
#: the episode list is built in memory)
MAX_SEEDS = 1_000_000


def check_seeds(seeds: list[int], value, what: str) -> list[int]:
    """``seeds`` sorted and deduplicated, or a ``ConfigError`` naming ``what`` (the argument:
    ``seeds``, or the CLI's ``--seeds``) when there are none or too many, or one is negative or
    above ``MAX_SEED``. ``value``: what was given (for the message)."""
    bad = [x for x in seeds if not 0 <= x <= MAX_SEED]
    if bad:
        raise ConfigError(f"{what}: expected seeds from 0 to {MAX_SEED} (2**63 - 1); found {bad[0]} in {value!r:.80}")
    return _count_ok(sorted(set(seeds)), len(set(seeds)), value, what)


def _count_ok(seeds: list[int], n: int, value, what: str) -> list[int]:
    if n < 1:
        raise ConfigError(f"{what}: expected at least one seed; found {value!r:.80}")
    if n > MAX_SEEDS:
        raise ConfigError(f"{what}: expected at most {MAX_SEEDS} seeds; found {n} in {value!r:.80}")
    return seeds


def parse_seeds(value: str | int, what: str | None = None) -> list[int]:
    """``30`` → seeds 0..29; ``3-7`` → 3..7; ``1,4,9`` → those seeds. ``what``: how messages name
    the argument (default ``guidefetch.errors.argument("seeds")``: ``seeds``, or the CLI's ``--seeds``).
    Counts and ranges are checked against ``MAX_SEEDS`` and ``MAX_SEED`` before they are built."""
    from guidefetch.errors import argument

    what = what or argument("seeds")
    s = str(value).strip()
    kind = "list" if "," in s else "range" if "-" in s else "count"
    try:     # only the integers: int() refuses non-digits (and digit strings past its length limit)
        ints = [int(x) for x in (s.split(",") if kind == "list" else s.split("-", 1) if kind == "range" else [s])
                if kind != "list" or x.strip()]
    except ValueError:
        ints = []
    if not ints or (kind == "count" and ints[0] < 0):
        raise ConfigError(f"{what}: expected a count (30), a range (3-7) or a list (1,4,9); found {value!r:.80}")
    if kind == "list":
        return check_seeds(ints, value, what)
    if kind == "range":
        lo, hi = ints
        if lo > hi:
            raise ConfigError(f"{what}: expected a range FIRST-LAST with FIRST <= LAST (3-7); found {value!r:.80}")
        check_seeds([lo, hi], value, what)
        return _count_ok(list(range(lo, hi + 1)) if hi - lo < MAX_SEEDS else [], hi - lo + 1, value, what)
    n = ints[0]
    return _count_ok(list(range(n)) if n <= MAX_SEEDS else [], n, value, what)


def check_folder(path: Path, what: str) -> None:
    """A ``ConfigError`` naming ``what`` (the argument or flag, e.g. ``--out``) when a file stands
    where the folder ``path`` or one of its parents should be (a folder that does not exist yet is
    fine: it is made later)."""
    for p in (path, *path.parents):
        if p.exists():
            if not p.is_dir():
                where = "is" if p == path else f"is under {p}, which is"
                raise ConfigError(f"{what}: {path} {where} a file, not a folder; expected a folder (a new one, "
                                  "or one this command wrote)")
            return


def episode_list(scenes, seeds, provenances, schedules, planner: str | None = None) -> list[Episode]:
    """Full cross product in a stable order (scene, seed, provenance, schedule); ``planner``: the
    label of the custom planner of the ``online`` episodes (:attr:`Episode.planner`)."""
    from guidefetch.scenes.scene import known_scenes

    scenes = _split(scenes, known_scenes(), "--scenes")
    provenances = _split(provenances, PROVENANCES, "--provenance")
    schedules = _split(schedules, SCHEDULE_REQUESTS, "--schedules")
    seeds = parse_seeds(seeds) if not isinstance(seeds, list) else seeds
    return [Episode(sc, sd, pv, sh).with_planner(planner)
            for sc in scenes for sd in seeds for pv in provenances for sh in schedules]


def code_version() -> str:
    """Package version plus the git commit (and ``-dirty``) when run from a checkout."""
    from guidefetch._core import __version__

    root = Path(__file__).resolve().parents[3]   # the checkout: runner/ guidefetch/ python/ <root>
    try:
        rev = subprocess.run(["git", "-C", str(root), "rev-parse", "--short", "HEAD"], capture_output=True,
                             text=True, timeout=5).stdout.strip()
        dirty = subprocess.run(["git", "-C", str(root), "status", "--porcelain", "--untracked-files=no"],
                               capture_output=True, text=True, timeout=5).stdout.strip()
    except (OSError, subprocess.SubprocessError):
        rev, dirty = "", ""
    return f"{__version__}+{rev}{'-dirty' if dirty else ''}" if rev else __version__


def _fsync_dir(path: Path) -> None:
    try:
        fd = os.open(path, os.O_RDONLY)
    except OSError:
        return
    try:
        os.fsync(fd)
    finally:
        os.close(fd)


def try_lock_exclusive(path: Path, note: str = "") -> IO | None:
    """Open ``path`` and take an exclusive, non-blocking ``flock`` on it: the open file (close it
    to release) or ``None`` if another live process holds it. The kernel drops the lock when its
    holder dies, so a killed run never leaves a stale lock. ``note`` (e.g. the pid) is written
    into the file for whoever finds it locked."""
    import fcntl

    f = open(path, "a+")  # noqa: SIM115  (returned open: the caller holds the lock until it closes it)
    try:
        fcntl.flock(f, fcntl.LOCK_EX | fcntl.LOCK_NB)
    except BlockingIOError:
        f.close()
        return None
    if note:
        f.seek(0)
        f.truncate()
        f.write(note + "\n")
        f.flush()
    return f


def write_json_atomic(path: Path, obj) -> None:
    """temp → fsync → rename, so a reader sees the old or the new file, never a torn one."""
    path = Path(path)
    tmp = path.with_name(path.name + ".tmp")
    data = json.dumps(obj, indent=2, sort_keys=True, allow_nan=False) + "\n"
    try:
        with open(tmp, "w", encoding="utf-8") as f:
            f.write(data)
            f.flush()
            os.fsync(f.fileno())
        os.replace(tmp, path)
    except OSError as e:
        tmp.unlink(missing_ok=True)
        raise RecordError(f"could not write {path}: {e.strerror or e} (earlier files are intact)") from e
    _fsync_dir(path.parent)


def _check_finite(obj, where: str = "record") -> None:
    if isinstance(obj, float) and not math.isfinite(obj):
        raise RecordError(f"{where}: non-finite number {obj!r} (records hold only finite numbers or null)")
    if isinstance(obj, dict):
        for k, v in obj.items():
            _check_finite(v, f"{where}.{k}")
    elif isinstance(obj, (list, tuple)):
        for i, v in enumerate(obj):
            _check_finite(v, f"{where}[{i}]")


class RecordStore:
    """Append-only ``records.jsonl`` with torn-line repair and per-key uniqueness."""

    def __init__(self, run_dir: str | Path):
        self.dir = Path(run_dir)
        self.path = self.dir / "records.jsonl"
        self.repaired_bytes = 0
        self._keys: set[tuple] | None = None   # loaded (after repair) on the first append

    def repair(self) -> int:
        """Cut a torn (unterminated or unparsable) last line; return the bytes removed.

        Reads only the file's tail (records are small), and leaves non-regular files (e.g. a
        device) alone: their size says nothing about their content."""
        if not self.path.exists():
            return 0
        import stat

        st = os.stat(self.path)
        if not stat.S_ISREG(st.st_mode) or st.st_size == 0:
            return 0
        size = st.st_size
        with open(self.path, "rb+") as f:
            window = 1 << 16
            while True:       # grow the tail window until it holds the last two line breaks
                start = max(0, size - window)
                f.seek(start)
                tail = f.read(size - start)
                body = tail[:-1] if tail.endswith(b"\n") else tail
                if b"\n" in body or start == 0:
                    break
                window *= 4
            if not tail.endswith(b"\n"):
                keep = start + tail.rfind(b"\n") + 1
            else:
                # a complete but corrupt last line (e.g. zero-filled block after a crash) is cut too
                last = start + body.rfind(b"\n") + 1
                try:
                    json.loads(tail[last - start:])
                    keep = size
                except ValueError:
                    keep = last
            if keep < size:
                f.truncate(keep)
                f.flush()
                os.fsync(f.fileno())
                self.repaired_bytes += size - keep
                print(f"records: repaired a torn last line in {self.path} ({size - keep} bytes removed)",
                      file=sys.stderr)
            return size - keep

    def read(self) -> list[dict]:
        if not self.path.exists() or not self.path.is_file():   # a device holds no records
            return []
        return [rec for _, rec in read_json_lines(self.path, torn_last="error",
                                                  hint="; run with --resume to repair")]

    def done_keys(self) -> set[tuple]:
        return {record_key(r) for r in self.read()}

    def iter_records(self) -> Iterator[dict]:
        yield from self.read()

    def append(self, record: dict) -> None:
        """Append one record (fsynced). The first append of a store repairs a torn last line and
        loads the keys on file; a second record for the same episode key is refused."""
        _check_finite(record, record.get("episode_id", "record"))
        if self._keys is None:
            self.repair()
            self._keys = self.done_keys()
        key = record_key(record)
        if key in self._keys:
            raise RecordError(f"{self.path}: a record for episode {record.get('episode_id', key)} is already "
                              f"stored (records are unique per (scene, seed, provenance, schedule))")
        line = json.dumps(record, sort_keys=True, allow_nan=False, separators=(",", ":")) + "\n"
        self.dir.mkdir(parents=True, exist_ok=True)
        before = self.path.stat().st_size if self.path.exists() else 0
        try:
            with open(self.path, "a", encoding="utf-8") as f:
                f.write(line)
                f.flush()
                os.fsync(f.fileno())
        except OSError as e:
            # A partial write (e.g. ENOSPC) is cut back so earlier records stay intact and parseable.
            try:
                with open(self.path, "rb+") as f:
                    f.truncate(before)
            except OSError:
                pass  # the next repair() cuts the torn line
            raise RecordError(
                f"could not append to {self.path}: {e.strerror or e}; earlier records are intact "
                f"(free space and rerun with --resume)") from e
        self._keys.add(key)
