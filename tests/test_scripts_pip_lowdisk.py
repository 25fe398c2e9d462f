"""scripts/pip_lowdisk.py (how CI installs the test extras): large wheels one pip call each,
skipped names left out, an optional group rolled back with a SKIPPED line on failure, and a
required group failing with one error line. pip itself is replaced by a recorder."""
from __future__ import annotations

import importlib.util
import subprocess
from pathlib import Path

import pytest

SCRIPT = Path(__file__).resolve().parents[1] / "scripts" / "pip_lowdisk.py"


@pytest.fixture
def lowdisk(monkeypatch):
    spec = importlib.util.spec_from_file_location("pip_lowdisk", SCRIPT)
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    calls: list[list[str]] = []
    state = {"fail_on": None, "resolution": ["torch==2.15.0", "nvidia-cudnn-cu13==9.26.0.51", "triton==3.9.0",
                                             "sympy==1.14.0", "tensordict==0.15.7"], "check": ""}

    def pip(args):
        calls.append(list(args))
        if state["fail_on"] and state["fail_on"] in args:
            raise subprocess.CalledProcessError(1, ["pip", *args])

    def run(cmd, *a, **k):
        calls.append(list(cmd[3:]))
        return subprocess.CompletedProcess(cmd, 0, stdout=state["check"], stderr="")

    monkeypatch.setattr(mod, "_pip", pip)
    monkeypatch.setattr(mod, "_resolution", lambda reqs: list(state["resolution"]))
    monkeypatch.setattr(mod, "_installed", lambda: {"sympy"})
    monkeypatch.setattr(mod.subprocess, "run", run)
    monkeypatch.delenv("GUIDEFETCH_REQUIRE_TEST_EXTRAS", raising=False)
    return mod, calls, state


def test_large_wheels_go_one_per_call_and_skipped_names_are_left_out(lowdisk):
    mod, calls, state = lowdisk
    state["check"] = "torch 2.15.0 requires triton, which is not installed.\n"
    assert mod.main(["--skip", "triton", "torch==2.15.0", "tensordict==0.15.7"]) == 0
    installs = [c for c in calls if c[:1] == ["install"]]
    assert installs == [["install", "-q", "--no-deps", "torch==2.15.0"],
                        ["install", "-q", "--no-deps", "nvidia-cudnn-cu13==9.26.0.51"],
                        ["install", "-q", "--no-deps", "sympy==1.14.0", "tensordict==0.15.7"]]
    assert ["check"] in calls                         # pip check instead of a resolving install


def test_a_missing_requirement_other_than_the_skipped_one_is_an_error(lowdisk, capsys):
    mod, calls, state = lowdisk
    state["check"] = "rsl-rl-lib 5.5.1 requires onnx, which is not installed.\n"
    assert mod.main(["--skip", "triton", "torch==2.15.0"]) == 1
    assert "expected only the skipped triton missing" in capsys.readouterr().err


def test_optional_group_failure_rolls_back_what_it_added_and_says_skipped(lowdisk, capsys):
    mod, calls, state = lowdisk
    state["fail_on"] = "nvidia-cudnn-cu13==9.26.0.51"      # e.g. no space left while unpacking
    assert mod.main(["--optional", "training", "torch==2.15.0"]) == 0
    out = capsys.readouterr().out
    assert "SKIPPED test extras training" in out
    uninstall = [c for c in calls if c[:1] == ["uninstall"]]
    assert uninstall == [["uninstall", "-q", "-y", "torch", "nvidia-cudnn-cu13"]]   # not sympy: it was there


def test_required_group_failure_is_fatal_even_when_optional_if_the_env_says_so(lowdisk, monkeypatch, capsys):
    mod, calls, state = lowdisk
    state["fail_on"] = "torch==2.15.0"
    assert mod.main(["torch==2.15.0"]) == 1
    assert "pip_lowdisk: error" in capsys.readouterr().err
    monkeypatch.setenv("GUIDEFETCH_REQUIRE_TEST_EXTRAS", "1")
    assert mod.main(["--optional", "training", "torch==2.15.0"]) == 1
    assert not [c for c in calls if c[:1] == ["uninstall"]]
