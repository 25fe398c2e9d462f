"""Cross-backend report flags contact-count anomalies (gripper touching on one backend only)."""
import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "tools"))
from cross_backend import compare, contact_anomalies  # noqa: E402


def _rec(success, gate=None, frac=1.0):
    return {"success": success, "first_failed_gate": gate, "lift": None if frac is None else {"contact_fraction": frac}}


def test_one_sided_bilateral_contact_failure_is_flagged():
    cpu = {"a": _rec(True), "b": _rec(True), "c": _rec(False, "hold.tilt")}
    warp = {"a": _rec(True), "b": _rec(False, "grasp.bilateral_contact", None), "c": _rec(False, "hold.tilt")}
    got = contact_anomalies(cpu, warp)
    assert [x["episode_id"] for x in got] == ["b"]
    assert compare(cpu, warp)["contact_anomalies"] == got


def test_zero_hold_contacts_on_one_side_is_flagged_even_when_verdicts_agree():
    cpu = {"a": _rec(False, "hold.contact_fraction", 0.5)}
    warp = {"a": _rec(False, "hold.contact_fraction", 0.0)}
    assert contact_anomalies(cpu, warp)[0]["why"].startswith("zero hold contacts")
    assert contact_anomalies(cpu, cpu) == []
