"""``guidefetch plan``: the scripted reference, online plans against a loopback server, exit codes."""
from __future__ import annotations

import json

import pytest

from fake_llm_server import FakeLLMServer, free_port
from guidefetch import _core
from guidefetch.cli import main

PAR = _core.scripted_plan_json("home", "parallel")


@pytest.fixture(autouse=True)
def no_llm_env(monkeypatch):
    for k in ("GUIDEFETCH_LLM_ENDPOINT", "GUIDEFETCH_LLM_MODEL", "GUIDEFETCH_LLM_API"):
        monkeypatch.delenv(k, raising=False)


@pytest.mark.parametrize("scene", ["home", "supermarket", "hospital"])
@pytest.mark.parametrize("schedule", ["sequential", "parallel"])
def test_scripted_prints_the_reference_plan(scene, schedule, capsys):
    assert main(["plan", "--scripted", "--scene", scene, "--schedule", schedule, "--json"]) == 0
    out = capsys.readouterr().out
    assert out.strip() == _core.scripted_plan_json(scene, schedule)
    assert len(json.loads(out)["actions"]) == 4


def test_scripted_unknown_scene_exits_1(capsys):
    assert main(["plan", "--scripted", "--scene", "moon", "--schedule", "parallel", "--json"]) == 1
    out = json.loads(capsys.readouterr().out)
    assert out["ok"] is False and "moon" in json.dumps(out["errors"])


def test_bad_schedule_is_a_command_line_error():
    with pytest.raises(SystemExit) as ei:
        main(["plan", "--scripted", "--scene", "home", "--schedule", "both"])
    assert ei.value.code == 2


@pytest.mark.parametrize("api", ["openai", "ollama"])
def test_online_plan_json_record(api, capsys):
    with FakeLLMServer([{"content": "```json\n" + PAR + "\n```"}]) as srv:
        rc = main(["plan", "--scene", "home", "--schedule", "parallel", "--seed", "5", "--endpoint",
                   srv.url(api), "--model", "frob/qwen3.5-instruct:4b", "--api", api, "--json"])
    assert rc == 0
    out = json.loads(capsys.readouterr().out)
    assert out["ok"] and out["accepted"] and out["agreement_with_scripted"] is True
    assert out["episode_id"] == "home-s05-online-parallel" and out["provenance"] == "online"
    assert out["validation"] == {"accepted": True, "errors": []}
    assert out["raw"].startswith("```json") and out["normalized"] == json.loads(PAR)
    llm = out["llm"]
    assert llm["client"] == api and llm["template_id"] == "t1" and llm["model"] == "frob/qwen3.5-instruct:4b"
    assert llm["attempts"][0]["outcome"] == "accepted"


def test_env_configures_the_endpoint_and_instruction_flag(monkeypatch, capsys):
    with FakeLLMServer([{"content": PAR}]) as srv:
        monkeypatch.setenv("GUIDEFETCH_LLM_ENDPOINT", srv.ollama_url)
        monkeypatch.setenv("GUIDEFETCH_LLM_MODEL", "qwen-test")
        monkeypatch.setenv("GUIDEFETCH_LLM_API", "ollama")
        rc = main(["plan", "--scene", "home", "--schedule", "parallel", "--instruction", "Fetch my cup.", "--json"])
    assert rc == 0
    out = json.loads(capsys.readouterr().out)
    assert srv.requests[0]["path"] == "/api/chat" and srv.requests[0]["body"]["model"] == "qwen-test"
    assert "Instruction: Fetch my cup." in out["llm"]["prompt"] and out["llm"]["template_id"] == "custom"


def test_invalid_plan_exits_0_unless_required_valid(capsys):
    with FakeLLMServer([{"content": "I cannot help with that."}]) as srv:
        args = ["plan", "--scene", "home", "--schedule", "parallel", "--endpoint", srv.openai_url,
                "--model", "m", "--max-attempts", "2", "--json"]
        assert main(args) == 0
        out = json.loads(capsys.readouterr().out)
        assert out["accepted"] is False and out["first_failed_gate"] == "plan.invalid"
        assert [a["outcome"] for a in out["llm"]["attempts"]] == ["rejected", "rejected"]
        assert out["validation"]["errors"][0]["rule"].startswith("parse.")
        assert main(args + ["--require-valid"]) == 1
        assert json.loads(capsys.readouterr().out)["accepted"] is False  # record still printed


def test_unreachable_server_still_produces_a_record(capsys):
    rc = main(["plan", "--scene", "home", "--schedule", "sequential", "--endpoint",
               f"http://127.0.0.1:{free_port()}", "--model", "m", "--timeout-s", "1", "--deadline-s", "3", "--json"])
    assert rc == 0
    out = json.loads(capsys.readouterr().out)
    assert out["llm"]["attempts"][0]["outcome"] == "error" and not out["accepted"]


def test_api_without_endpoint_is_a_config_error(capsys):
    assert main(["plan", "--scene", "home", "--schedule", "parallel", "--api", "ollama", "--json"]) == 1
    out = json.loads(capsys.readouterr().out)
    assert out["ok"] is False and "needs an endpoint" in out["errors"][0]["message"]


def test_human_output(capsys):
    with FakeLLMServer([{"content": PAR}]) as srv:
        assert main(["plan", "--scene", "home", "--schedule", "parallel", "--endpoint", srv.openai_url,
                     "--model", "m"]) == 0
    text = capsys.readouterr().out
    assert "ACCEPTED" in text and "attempt 1: accepted" in text and "agreement with scripted: True" in text


def test_protocol_names_the_condition_and_refuses_contradicting_flags():
    from guidefetch.errors import ConfigError
    from guidefetch.llm.config import ClientConfig

    assert ClientConfig.protocol_overrides("paper") == {"max_attempts": 1, "use_schema": False}
    assert ClientConfig.protocol_overrides("constrained") == {"max_attempts": 3, "use_schema": True}
    assert ClientConfig.protocol_overrides("constrained", 5) == {"max_attempts": 5, "use_schema": True}
    for kw, msg in (({"max_attempts": 3}, "sends 1 request"), ({"use_schema": True}, "sends no schema")):
        with pytest.raises(ConfigError, match=msg):
            ClientConfig.protocol_overrides("paper", **kw)
    with pytest.raises(ConfigError, match="expected --llm-max-attempts >= 2"):
        ClientConfig.protocol_overrides("constrained", 1)
    assert ClientConfig(**ClientConfig.protocol_overrides("paper")).plan_source()["protocol"] == "paper"
    assert ClientConfig().protocol == "constrained"
    assert ClientConfig(max_attempts=1).protocol == "custom"


def test_table1_shows_first_request_validity_and_agreement_per_protocol(tmp_path):
    """Two small real runs of one episode set, under the paper's protocol and the constrained one,
    against a loopback server, plus the scripted plans: Table 1 keeps the protocols apart."""
    from guidefetch.analysis.load import load_runs
    from guidefetch.analysis.tables import all_tables

    def answer(path, body):      # a valid plan on the second request of a conversation, junk first
        user = body["messages"][1]["content"]
        schedule = "parallel" if "Selected schedule: parallel" in user else "sequential"
        if len(body["messages"]) < 3:
            return {"content": "I would send the robots somewhere."}
        return {"content": _core.scripted_plan_json("home", schedule)}

    common = ["--scenes", "home", "--seeds", "1", "--no-progress"]
    assert main(["reproduce", *common, "--provenance", "scripted", "--out", str(tmp_path / "s")]) == 0
    with FakeLLMServer([answer]) as srv:
        for proto in ("paper", "constrained"):
            assert main(["reproduce", *common, "--provenance", "online", "--protocol", proto, "--endpoint",
                         srv.url("openai"), "--api", "openai", "--model", "fake", "--out", str(tmp_path / proto)]) == 0
    df = load_runs([tmp_path / "s", tmp_path / "paper", tmp_path / "constrained"]).frame
    t1 = all_tables(df)[0].frame
    rows = {(r["evaluation"], r["provenance"]): (r["k"], r["n"]) for r in t1.iter_rows(named=True)}
    # paper: the first answer counts and it is junk; constrained: the re-ask is accepted
    assert rows[("First-request validity", "online (paper, rotated)")] == (0, 2)
    assert rows[("Normalized-plan agreement", "online (paper, rotated)")] == (0, 2)
    assert rows[("First-request validity", "online (constrained, rotated)")] == (0, 2)
    assert rows[("Normalized-plan agreement", "online (constrained, rotated)")] == (2, 2)
    assert any("Several online conditions" in n for n in all_tables(df)[0].notes)
