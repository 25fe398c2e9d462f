"""Train several tasks side by side on one GPU (the device run): one process per task, each with
its own wall-clock budget, staggered starts, stdout to ``OUT/<task>/stdout.log``.

``python -m guidefetch.train.run_all --out DIR --device cuda JOB ...``, each JOB
``task:num_envs:time_limit_s``, e.g. ``guider-gait:4096:300 fetcher-gait:4096:300 guider-nav:2048:240``.
Prints each task's ``summary.json``; exit 1 if any task failed.
"""
from __future__ import annotations

import argparse
import json
import subprocess
import sys
import time
from pathlib import Path


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("jobs", nargs="+", help="task:num_envs:time_limit_s")
    ap.add_argument("--out", required=True)
    ap.add_argument("--device", default="cuda")
    ap.add_argument("--iterations", type=int, default=100000)
    ap.add_argument("--stagger-s", type=float, default=5.0)
    args = ap.parse_args(argv)
    procs = []
    for job in args.jobs:
        try:
            task, envs, limit = job.split(":")
        except ValueError:
            print(f"error: job expected task:num_envs:time_limit_s, found {job!r}", file=sys.stderr)
            return 2
        out = Path(args.out) / task
        out.mkdir(parents=True, exist_ok=True)
        cmd = [sys.executable, "-m", "guidefetch.commands.train", task, "--envs", envs, "--iterations",
               str(args.iterations), "--device", args.device, "--out", str(out), "--time-limit-s", limit]
        log = open(out / "stdout.log", "w")  # noqa: SIM115  (the child's stdout for its whole run)
        procs.append((task, out, subprocess.Popen(cmd, stdout=log, stderr=subprocess.STDOUT), time.time()))
        time.sleep(args.stagger_s)
    rc = 0
    for task, out, p, t0 in procs:
        code = p.wait()
        print(f"== {task}: exit {code} after {time.time() - t0:.0f} s", flush=True)
        s = out / "summary.json"
        if code == 0 and s.is_file():
            print(json.dumps(json.loads(s.read_text())), flush=True)
        else:
            rc = 1
            print((out / "stdout.log").read_text()[-3000:], flush=True)
    return rc


if __name__ == "__main__":
    sys.exit(main())
