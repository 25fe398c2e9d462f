"""Loading run records (``runs/NAME/records.jsonl``) into one typed, flat polars frame.

One row per episode. Nested record fields are flattened with dotted names that follow the
record's own nesting (``terminal.b_grasp``, ``lift.peak_rise_m``, ``paths_m.total``,
``segments_m.fetcher.start_pickup``, ``plan.validation.accepted``, ``llm.model`` ...), so every
number in a table can be traced back to one field of one line; ``run``, ``source`` and ``line``
say where that line is.

``planner`` is the episode's *plan source*, derived once here (:func:`plan_source_of`) and the key
of every table and figure: ``scripted``, ``online`` (the built-in LLM) or, for an ``online``
episode of a custom planner (``config.llm.api == "planner"``), the planner's label
(``config.llm.planner``). ``provenance`` stays the record's word (``scripted`` or ``online``).

The column types come from :data:`FLAT_SCHEMAS`, keyed by the record's ``schema_version``.
A line that is not a valid record raises :class:`~guidefetch.errors.RecordError` naming the
file and line. The one exception is a *torn last line* (the file's final line, without its
newline, that does not parse: the runner crashed while writing it); it is skipped with a
:class:`TornRecordWarning` and listed in :attr:`LoadResult.skipped`, never silently.
Two episodes with the same key ``(scene, seed, planner, schedule)``, online condition and requested
schedule anywhere in the loaded runs are an error: a run must never be counted twice.

An episode run with ``--schedules auto`` has ``schedule`` = the schedule it chose and
``schedule_choice.requested`` = ``"auto"`` (null for the episodes of a fixed schedule), with
``schedule_choice.chosen``, ``.reference`` and ``.estimated_makespan_s.<schedule>``;
:func:`fixed_schedule_episodes` and :func:`auto_episodes` split a frame by it.
"""
from __future__ import annotations

import re
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import polars as pl

from guidefetch import vocab
from guidefetch.analysis.config import PROVENANCE_ORDER, SCHEDULE_ORDER
from guidefetch.errors import RecordError
from guidefetch.runner.store import TornRecordWarning, read_json_lines  # noqa: F401  (re-exported)

RECORDS_FILE = "records.jsonl"
KEY = ("scene", "seed", "provenance", "schedule")
#: the column that tells an episode run with ``--schedules auto`` (``"auto"``) from one of a fixed
#: schedule (null)
REQUESTED = "schedule_choice.requested"

# record segment names, in the executor's route enumeration order
ROUTES = vocab.ROUTES
TERMINALS = ("b_visit", "b_pickup", "b_grasp", "b_lift", "b_retain", "b_delivery")
LIFT_FLOATS = (
    "peak_rise_m", "retained_rise_m", "contact_fraction", "min_separation_m",
    "max_tilt_deg", "max_grasp_ref_distance_m",
)

# (flat column, dtype, nullable). The path into the record is the column name split on "."
# (segment names keep their own dot); derived columns are documented inline.
_V1: list[tuple[str, pl.DataType | type[pl.DataType], bool]] = [
    ("schema_version", pl.Int64, False),
    ("episode_id", pl.Utf8, False),
    ("scene", pl.Utf8, False),
    ("seed", pl.Int64, False),
    ("provenance", pl.Utf8, False),
    ("planner", pl.Utf8, False),  # derived: the plan source (plan_source_of)
    ("schedule", pl.Utf8, False),
    ("backend", pl.Utf8, False),
    ("plan.validation.accepted", pl.Boolean, False),
    ("plan.validation.error_rules", pl.List(pl.Utf8), False),  # rule id of each error
    ("plan.agreement_with_scripted", pl.Boolean, True),
    ("plan.has_normalized", pl.Boolean, False),  # derived: normalized plan is not null
    ("llm.model", pl.Utf8, True),
    ("llm.endpoint", pl.Utf8, True),
    ("llm.template_id", pl.Utf8, True),
    ("llm.protocol", pl.Utf8, True),  # derived: config.llm.protocol, or named from its attempts/schema
    ("llm.templates", pl.Utf8, True),  # derived: "rotated" (t*), "heldout" (p*) or "custom"
    ("llm.n_attempts", pl.Int64, True),  # derived: len(attempts)
    ("llm.latency_s", pl.Float64, True),  # derived: sum over attempts
    ("llm.prompt_tokens", pl.Int64, True),  # derived: sum over attempts
    ("llm.completion_tokens", pl.Int64, True),  # derived: sum over attempts
    ("llm.fallback", pl.Boolean, True),
    ("llm.replay", pl.Boolean, True),
    *[(f"terminal.{t}", pl.Boolean, False) for t in TERMINALS],
    ("success", pl.Boolean, False),
    ("first_failed_gate", pl.Utf8, True),
    ("failed_checks", pl.List(pl.Utf8), False),
    ("makespan_s", pl.Float64, True),
    ("sim_time_s", pl.Float64, False),
    *[(f"lift.{f}", pl.Float64, True) for f in LIFT_FLOATS[:4]],
    ("lift.final_contact", pl.Boolean, True),
    *[(f"lift.{f}", pl.Float64, True) for f in LIFT_FLOATS[4:]],
    ("paths_m.guider", pl.Float64, True),
    ("paths_m.fetcher", pl.Float64, False),
    ("paths_m.total", pl.Float64, False),
    *[(f"segments_m.{r}", pl.Float64, True) for r in ROUTES],
    # --schedules auto (null for an episode of a fixed schedule; guidefetch.schedule_choice)
    ("schedule_choice.requested", pl.Utf8, True),
    ("schedule_choice.chosen", pl.Utf8, True),
    ("schedule_choice.reference", pl.Utf8, True),
    *[(f"schedule_choice.estimated_makespan_s.{s}", pl.Float64, True) for s in SCHEDULE_ORDER],
    # --replan K: the episode's repairs (0 where none was asked; runner/repair.py)
    ("repairs", pl.Int64, False),
    ("timings.wall_s", pl.Float64, False),
    ("timings.plan_s", pl.Float64, False),
    ("code_version", pl.Utf8, False),
]

#: flat column layout per record ``schema_version``
FLAT_SCHEMAS: dict[int, list[tuple[str, pl.DataType | type[pl.DataType], bool]]] = {1: _V1}
#: columns added by the loader in front of every schema
LOCATION_COLUMNS: list[tuple[str, pl.DataType | type[pl.DataType]]] = [
    ("run", pl.Utf8), ("source", pl.Utf8), ("line", pl.Int64),
]


@dataclass
class LoadResult:
    """The loaded episodes and what was skipped on the way."""

    frame: pl.DataFrame
    sources: list[Path]
    skipped: list[str] = field(default_factory=list)  # "file:line: reason" of each torn line
    # every record as stored, (source, line, record) in file order: read once, with the frame
    raw: list[tuple[str, int, dict]] = field(default_factory=list)

    def raw_records(self) -> list[dict]:
        """Every record as stored (dicts, in file order)."""
        return [rec for _, _, rec in self.raw]


def frame_schema(schema_version: int) -> pl.Schema:
    """The polars schema of a frame loaded from records of ``schema_version``."""
    if schema_version not in FLAT_SCHEMAS:
        raise RecordError(
            f"unknown record schema_version {schema_version}; this analysis reads "
            f"{sorted(FLAT_SCHEMAS)}"
        )
    return pl.Schema(LOCATION_COLUMNS + [(c, t) for c, t, _ in FLAT_SCHEMAS[schema_version]])


def _type_ok(value, dtype: pl.DataType | type[pl.DataType]) -> bool:
    if dtype == pl.Boolean:
        return isinstance(value, bool)
    if dtype == pl.Int64:
        return isinstance(value, int) and not isinstance(value, bool)
    if dtype == pl.Float64:
        return isinstance(value, (int, float)) and not isinstance(value, bool)
    if dtype == pl.Utf8:
        return isinstance(value, str)
    if dtype == pl.List(pl.Utf8):
        return isinstance(value, list) and all(isinstance(v, str) for v in value)
    raise AssertionError(f"unhandled dtype {dtype}")


_MISSING = object()


def _get(rec: dict, path: tuple[str, ...]):
    cur = rec
    for p in path:
        if not isinstance(cur, dict):
            return _MISSING
        if p not in cur:
            return _MISSING
        cur = cur[p]
    return cur


def plan_source_of(rec: dict) -> str:
    """The plan source of a record: ``scripted``, ``online`` (the built-in LLM) or, for an ``online``
    episode whose ``config.llm`` is a custom planner's (``api == "planner"``), the planner's label
    (``config.llm.planner``). Records written before custom-planner ids named the label load the same
    way. Raises RecordError for a custom planner's record without a valid label."""
    if rec.get("provenance") != "online":
        return str(rec.get("provenance"))
    cfg = rec.get("config")
    llm = cfg.get("llm") if isinstance(cfg, dict) else None
    if not isinstance(llm, dict) or llm.get("api") != "planner":
        return "online"
    from guidefetch.errors import ConfigError
    from guidefetch.planners import RESERVED_LABELS, check_label

    label = llm.get("planner")
    try:
        check_label(label, "config.llm.planner")
    except ConfigError as e:
        raise RecordError(str(e)) from None
    if label in RESERVED_LABELS:
        raise RecordError(f"config.llm.planner: a custom planner's label, found the built-in {label!r}")
    return str(label)


def _protocol(llm_config) -> str | None:
    """The online condition of a record's ``config.llm``: its ``protocol``, or for records written
    before it was named, the one its attempts and schema make (``llm.config.protocol_of``)."""
    from guidefetch.llm.config import protocol_of

    if not isinstance(llm_config, dict):
        return None
    if isinstance(llm_config.get("protocol"), str):
        return llm_config["protocol"]
    n, schema = llm_config.get("max_attempts"), llm_config.get("use_schema")
    return None if n is None or schema is None else protocol_of(n, schema)


def _extract_v1(rec: dict, where: str) -> dict:
    """Flatten one schema-1 record; raise RecordError (with ``where``) on a contract breach."""

    def bad(msg: str) -> RecordError:
        return RecordError(f"{where}: {msg}", [{"rule": "record.field", "message": f"{where}: {msg}"}])

    for group in ("plan", "terminal", "paths_m", "segments_m", "timings"):
        if not isinstance(rec.get(group), dict):
            raise bad(f"field '{group}': expected an object, found {type(rec.get(group)).__name__}")
    for group in ("llm", "lift"):
        if group not in rec:
            raise bad(f"field '{group}': missing (expected an object or null)")
        if rec[group] is not None and not isinstance(rec[group], dict):
            raise bad(f"field '{group}': expected an object or null, found {type(rec[group]).__name__}")
    if not isinstance(_get(rec, ("plan", "validation")), dict):
        raise bad("field 'plan.validation': expected an object")

    out: dict = {}
    llm = rec["llm"]
    value: Any  # a JSON value, checked against dtype below
    for col, dtype, nullable in _V1:
        if col == "plan.validation.error_rules":
            errs = _get(rec, ("plan", "validation", "errors"))
            if not isinstance(errs, list):
                raise bad(f"field 'plan.validation.errors': expected a list, found {type(errs).__name__}")
            value = [e.get("rule", "") if isinstance(e, dict) else str(e) for e in errs]
        elif col == "planner":
            try:
                value = plan_source_of(rec)
            except RecordError as e:
                raise bad(str(e)) from None
        elif col == "plan.has_normalized":
            value = _get(rec, ("plan", "normalized")) not in (None, _MISSING)
        elif col.startswith("llm."):
            if llm is None:
                out[col] = None
                continue
            name = col[4:]
            attempts = llm.get("attempts")
            if name == "protocol":
                c = (rec.get("config") or {}).get("llm") if isinstance(rec.get("config"), dict) else None
                value = _protocol(c)
                out[col] = value
                continue
            if name == "templates":
                tid = str(llm.get("template_id") or "")
                out[col] = ("rotated" if re.fullmatch(r"t\d+", tid) else "heldout" if re.fullmatch(r"p\d+", tid)
                            else "custom" if tid == "custom" else None)
                continue
            if name in ("n_attempts", "latency_s", "prompt_tokens", "completion_tokens"):
                if not isinstance(attempts, list) or not all(isinstance(a, dict) for a in attempts):
                    raise bad("field 'llm.attempts': expected a list of objects")
                if name == "n_attempts":
                    value = len(attempts)
                else:
                    parts = [a.get(name) for a in attempts]
                    if not all(p is None or _type_ok(p, dtype if name != "latency_s" else pl.Float64) for p in parts):
                        raise bad(f"field 'llm.attempts[].{name}': expected numbers or null, found {parts!r}")
                    known = [p for p in parts if p is not None]
                    value = (float(sum(known)) if name == "latency_s" else int(sum(known))) if known else None
            else:
                value = llm.get(name)
                if name == "template_id" and value is not None and not isinstance(value, bool):
                    value = str(value)  # templates may be numbered or named
        elif col.startswith("segments_m."):
            value = rec["segments_m"].get(col[len("segments_m."):])
        elif col.startswith("lift.") and rec["lift"] is None:
            value = None  # no lift measurement (plan-invalid or failed before grasp)
        elif col.startswith("schedule_choice.") and rec.get("schedule_choice") is None:
            value = None  # a fixed schedule: no choice
        elif col == "repairs":
            value = len(rec.get("repairs") or [])  # absent: no repair asked
        else:
            value = _get(rec, tuple(col.split(".")))
        if value is _MISSING:
            raise bad(f"field '{col}': missing (expected {dtype}{' or null' if nullable else ''})")
        if value is None:
            if not nullable:
                raise bad(f"field '{col}': expected {dtype}, found null")
        elif not _type_ok(value, dtype):
            raise bad(f"field '{col}': expected {dtype}{' or null' if nullable else ''}, "
                      f"found {type(value).__name__} {value!r:.60}")
        if dtype == pl.Float64 and value is not None:
            value = float(value)
        out[col] = value

    # enumerations and the cross-field rules the tables rely on
    if out["provenance"] not in PROVENANCE_ORDER:
        raise bad(f"field 'provenance': expected one of {list(PROVENANCE_ORDER)}, found {out['provenance']!r}")
    if out["schedule"] not in SCHEDULE_ORDER:
        raise bad(f"field 'schedule': expected one of {list(SCHEDULE_ORDER)}, found {out['schedule']!r}")
    if out["schedule_choice.requested"] is not None and out["schedule_choice.chosen"] != out["schedule"]:
        raise bad(f"field 'schedule_choice.chosen': expected the record's schedule {out['schedule']!r}, "
                  f"found {out['schedule_choice.chosen']!r}")
    if out["success"] and out["makespan_s"] is None:
        raise bad("a successful episode must have a makespan_s, found null")
    if out["success"] and out["first_failed_gate"] is not None:
        raise bad(f"a successful episode has first_failed_gate {out['first_failed_gate']!r}")
    if not out["success"] and out["first_failed_gate"] is None:
        raise bad("a failed episode must name its first_failed_gate, found null")
    return out


_EXTRACT = {1: _extract_v1}


def _resolve(path: str | Path) -> tuple[str, Path]:
    p = Path(path)
    if p.is_dir():
        p = p / RECORDS_FILE
        run = p.parent.name
    else:
        run = p.parent.name
    if not p.is_file():
        raise RecordError(f"no run records at {p} (expected runs/NAME/{RECORDS_FILE} or a .jsonl file)")
    return run, p


def _read_rows(run: str, path: Path, skipped: list[str], raw: list[tuple[str, int, dict]]) -> list[dict]:
    rows = []
    for i, rec in read_json_lines(path, skipped):
        where = f"{path}:{i}"
        if not isinstance(rec, dict):
            raise RecordError(f"{where}: expected a JSON object, found {type(rec).__name__}")
        raw.append((str(path), i, rec))
        version = rec.get("schema_version")
        if version not in _EXTRACT or isinstance(version, bool):
            raise RecordError(f"{where}: unknown schema_version {version!r}; this analysis reads "
                              f"{sorted(_EXTRACT)}",
                              [{"rule": "record.schema_version", "message": f"{where}: {version!r}"}])
        row = _extract_v1(rec, where) if version == 1 else _EXTRACT[version](rec, where)
        row["run"], row["source"], row["line"] = run, str(path), i
        rows.append(row)
    return rows


def load_runs(paths: list[str | Path] | str | Path) -> LoadResult:
    """Load one or many runs (a run folder or a ``.jsonl`` file each) into one frame.

    All records must share one ``schema_version``. Raises RecordError for a bad line, an
    empty input, mixed schema versions, or a duplicated episode key across the inputs.
    """
    if isinstance(paths, (str, Path)):
        paths = [paths]
    if not paths:
        raise RecordError("no runs given to load")
    skipped: list[str] = []
    rows: list[dict] = []
    raw: list[tuple[str, int, dict]] = []
    sources: list[Path] = []
    for p in paths:
        run, f = _resolve(p)
        sources.append(f)
        rows.extend(_read_rows(run, f, skipped, raw))
    if not rows:
        raise RecordError(f"no records in {', '.join(map(str, sources))}")
    versions = sorted({r["schema_version"] for r in rows})
    if len(versions) != 1:
        raise RecordError(f"records mix schema versions {versions}; analyze one version at a time")
    schema = frame_schema(versions[0])
    frame = pl.DataFrame(rows, schema=schema, strict=True)

    # one record per episode, plan source and online condition: runs of several planners, or of one
    # episode set under two protocols (or wordings), load together, and the tables keep them apart
    # (tables.all_tables)
    cond = [pl.col("llm.protocol").fill_null(""), pl.col("llm.templates").fill_null(""),
            pl.col(REQUESTED).fill_null("")]
    keys = [*KEY, "planner"]
    dup = (
        frame.with_columns(cond[0].alias("_protocol"), cond[1].alias("_templates"), cond[2].alias("_requested"))
        .group_by([*keys, "_protocol", "_templates", "_requested"])
        .agg(pl.len().alias("n"), (pl.col("source") + ":" + pl.col("line").cast(pl.Utf8)).alias("at"))
        .filter(pl.col("n") > 1)
        .sort(keys)
    )
    if dup.height:
        first = dup.row(0, named=True)
        key = ", ".join(f"{k}={first[k]!r}" for k in keys)
        msg = (f"duplicate episode key ({key}) at {' and '.join(first['at'])}"
               f"{f' (and {dup.height - 1} more duplicated keys)' if dup.height > 1 else ''}; "
               "each (scene, seed, provenance, schedule) may appear once per plan source (planner), "
               "online condition (protocol, templates) and requested schedule (fixed or auto) across the "
               "loaded runs")
        raise RecordError(msg, [{"rule": "record.duplicate_key", "message": msg}])
    if frame.get_column(REQUESTED).is_not_null().any():     # auto episodes after the fixed ones of a key
        frame = frame.sort(["scene", "seed", "provenance", "schedule", REQUESTED], nulls_last=True)
    else:
        frame = frame.sort(["scene", "seed", "provenance", "schedule"])
    return LoadResult(frame=frame, sources=sources, skipped=skipped, raw=raw)


def fixed_schedule_episodes(df: pl.DataFrame) -> pl.DataFrame:
    """The episodes of a fixed schedule (sequential or parallel, as the experiment requested)."""
    return df.filter(pl.col(REQUESTED).is_null())


def auto_episodes(df: pl.DataFrame) -> pl.DataFrame:
    """The episodes run with the schedule ``auto`` (their ``schedule`` is the chosen one)."""
    return df.filter(pl.col(REQUESTED).is_not_null())
