#!/usr/bin/env python3
"""Run the parse → validate fuzz target for a CPU-time budget and keep what it finds.

Two engines, the same invariants (``guidefetch_core::validate::fuzz_check_one``):

- ``libfuzzer`` (default when ``cargo fuzz`` and a nightly toolchain are present): the cargo-fuzz
  target ``core/fuzz/fuzz_targets/parse_validate.rs``, coverage-guided. The committed seeds and the
  local corpus are read; new corpus entries go to a scratch directory (``--work``), so the repo's
  files are not touched. Stops when the process has used ``--cpu-s`` CPU seconds (not wall seconds:
  on a shared machine a niced fuzzer gets a fraction of a core) or ``--wall-s`` passes.
- ``stable``: the seeded xorshift mutator of ``core/tests/plan_fuzz_smoke.rs`` (stable Rust,
  ``--ignored`` long test) for ``--wall-s`` seconds.

Crashing inputs are copied to ``core/tests/fuzz_regressions/`` (replayed by
``core/tests/fuzz_regressions.rs``). The last line printed is a JSON summary.

    nice -n 19 python tools/fuzz_stable.py --cpu-s 3600 --wall-s 5400
"""
from __future__ import annotations

import argparse
import json
import os
import re
import shutil
import signal
import subprocess
import sys
import time
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]
FUZZ = REPO / "core" / "fuzz"
TARGET = "parse_validate"
REGRESSIONS = REPO / "core" / "tests" / "fuzz_regressions"
STAT_RE = re.compile(r"#(\d+)\s+\w+\s+cov: (\d+) ft: (\d+) corp: (\d+)")


def cpu_seconds(pid: int) -> float:
    """utime + stime of a live process (Linux /proc)."""
    fields = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()
    return (int(fields[11]) + int(fields[12])) / os.sysconf("SC_CLK_TCK")


def have_cargo_fuzz() -> bool:
    try:
        ok = subprocess.run(["cargo", "fuzz", "--version"], capture_output=True).returncode == 0
        tc = subprocess.run(["rustup", "toolchain", "list"], capture_output=True, text=True).stdout
    except OSError:
        return False
    return ok and "nightly" in tc


def run_libfuzzer(args) -> dict:
    work = Path(args.work)
    corpus, artifacts = work / "corpus", work / "artifacts"
    corpus.mkdir(parents=True, exist_ok=True)
    artifacts.mkdir(parents=True, exist_ok=True)
    subprocess.run(["cargo", "+nightly", "fuzz", "build", TARGET], cwd=FUZZ.parent, check=True)
    binary = next(FUZZ.glob(f"target/*/release/{TARGET}"))
    seeds = [d for d in (FUZZ / "seeds", FUZZ / "corpus" / TARGET) if d.is_dir()]
    cmd = [str(binary), f"-artifact_prefix={artifacts}/", "-max_len=4096", "-timeout=5", "-rss_limit_mb=2048",
           f"-max_total_time={int(args.wall_s)}", "-print_final_stats=1", str(corpus), *map(str, seeds)]
    log = open(work / "fuzz.log", "w")  # noqa: SIM115  (the fuzzer's stdout while it runs; closed below)
    p = subprocess.Popen(cmd, stdout=log, stderr=subprocess.STDOUT)
    t0, cpu = time.monotonic(), 0.0
    while p.poll() is None:
        time.sleep(5)
        try:
            cpu = cpu_seconds(p.pid)
        except (OSError, IndexError):
            break
        if cpu >= args.cpu_s:
            p.send_signal(signal.SIGINT)  # libFuzzer prints its final stats and exits
            break
    p.wait()
    log.close()
    text = (work / "fuzz.log").read_text(errors="replace")
    stats = STAT_RE.findall(text)
    execs, cov, ft, corp = map(int, stats[-1]) if stats else (0, 0, 0, 0)
    m = re.search(r"stat::number_of_executed_units:\s+(\d+)", text)
    execs = int(m.group(1)) if m else execs
    crashes = sorted(artifacts.glob("*"))
    return {"engine": "libfuzzer", "cpu_s": round(cpu, 1), "wall_s": round(time.monotonic() - t0, 1),
            "execs": execs, "cov": cov, "features": ft, "corpus": corp, "crashes": [c.name for c in crashes],
            "crash_files": crashes}


def run_stable(args) -> dict:
    t0 = time.monotonic()
    r = subprocess.run(["cargo", "test", "--release", "-q", "-p", "guidefetch-core", "--test", "plan_fuzz_smoke",
                        "--", "--ignored", "--nocapture", "long_randomized_run"], cwd=REPO, capture_output=True,
                       text=True, env=os.environ | {"GUIDEFETCH_FUZZ_SECS": str(int(args.wall_s))})
    m = re.search(r"plan_fuzz_smoke: (\d+) inputs", r.stdout)
    return {"engine": "stable", "wall_s": round(time.monotonic() - t0, 1), "execs": int(m.group(1)) if m else 0,
            "crashes": [] if r.returncode == 0 else ["see the panic message above"], "crash_files": [],
            "output_tail": (r.stdout + r.stderr)[-2000:] if r.returncode else ""}


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--engine", choices=["auto", "libfuzzer", "stable"], default="auto")
    ap.add_argument("--cpu-s", type=float, default=3600.0, help="CPU seconds of fuzzing (libfuzzer)")
    ap.add_argument("--wall-s", type=float, default=5400.0, help="wall-clock cap in seconds")
    ap.add_argument("--work", default="/tmp/guidefetch-fuzz", help="scratch corpus/artifacts directory")
    args = ap.parse_args()
    engine = args.engine if args.engine != "auto" else ("libfuzzer" if have_cargo_fuzz() else "stable")
    res = run_libfuzzer(args) if engine == "libfuzzer" else run_stable(args)
    REGRESSIONS.mkdir(parents=True, exist_ok=True)
    for c in res.pop("crash_files"):
        shutil.copy(c, REGRESSIONS / c.name)
    print(json.dumps(res))
    return 1 if res["crashes"] else 0


if __name__ == "__main__":
    sys.exit(main())
