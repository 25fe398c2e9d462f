"""``guidefetch validate FILE|- --scene S --schedule X [--json]``: parse, normalize and validate
one plan (raw model text is fine: prose and code fences are tolerated and noted).

Exit 0 when accepted (prints the normalized plan and its levels), 1 for any parse or validation
failure, including an unreadable file or invalid UTF-8, 2 only for a wrong command line.
"""
from __future__ import annotations

import argparse
import json
import sys
from typing import Any

from guidefetch import SCENES, SCHEDULES, _core


def add_parser(subparsers) -> None:
    p = subparsers.add_parser("validate", help="validate a plan file against a scene and schedule",
                              description=__doc__.splitlines()[0])
    p.add_argument("file", help="plan file (raw model text or plan JSON); '-' reads standard input")
    p.add_argument("--scene", required=True, choices=SCENES)
    p.add_argument("--schedule", required=True, choices=SCHEDULES)
    p.add_argument("--json", action="store_true", help="print the result as one JSON object")
    p.set_defaults(func=run)


def _read(path: str) -> bytes:
    if path == "-":
        return sys.stdin.buffer.read()
    with open(path, "rb") as f:
        return f.read()


def run(args: argparse.Namespace) -> int:
    result: dict[str, Any]  # the core's JSON verdict, or the same shape for an unreadable file
    try:
        data = _read(args.file)
    except OSError as e:
        result = {"accepted": False, "plan": None, "notes": [], "levels": None,
                  "errors": [{"rule": "input.unreadable",
                              "message": f"cannot read plan file {args.file!r}: {e.strerror or e}"}]}
    else:
        result = json.loads(_core.validate_plan_bytes(data, args.scene, args.schedule))
    if args.json:
        print(json.dumps(result))
    elif result["accepted"]:
        levels = " | ".join(", ".join(level) for level in result["levels"])
        print(f"accepted ({args.scene}, {args.schedule}): levels {levels}")
        for n in result["notes"]:
            print(f"  note: {n}")
    else:
        print(f"rejected ({args.scene}, {args.schedule}): {len(result['errors'])} error(s)")
        for err in result["errors"]:
            print(f"  [{err['rule']}] {err['message']}")
    return 0 if result["accepted"] else 1
