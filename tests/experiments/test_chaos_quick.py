"""``rmae chaos --quick`` on the real system (launcher, every service, the sim gateway, the
secured bus, lock-step): one SIGKILL per process, the model-store crashed mid-write and on a full
disk, the intruder, 10^3 payloads per key and identity, and hostile commands."""

from __future__ import annotations

import json

import pytest

from experiments.chaos.kills import TARGETS
from experiments.chaos.run import run_chaos


@pytest.mark.slow
@pytest.mark.timeout(1500)
def test_the_system_survives_kills_garbage_intruders_and_hostile_commands(tmp_path):
    doc = run_chaos("elbow1", tmp_path, quick=True, echo=lambda *_: None)
    kills = doc["kills"]
    assert [k["target"] for k in kills] == list(TARGETS)
    for k in kills:
        where = json.dumps({x: k[x] for x in k if x != "timeline"})
        assert k["error"] is None and k["back_to_nominal_s"] is not None, where
        assert k["state_recovered"] and k["authority_back"], where
        assert k["stale_actuations"] in (None, 0), where
        assert k["lost"] == {"snapshots": 0, "rupture_state": 0, "samples": 0}, where
    sc = doc["store_crashes"]
    assert sc["intact"] == sc["trials"] == 5 and sc["torn_loaded"] == 0
    fd = doc["full_disk"]
    if fd["available"]:
        assert fd["clear_error"] and fd["lost"] == 0 and fd["leftover_tmp"] == 0
    it = doc["intruder"]
    assert it["unauthenticated_connect"] == "refused"
    assert it["actuations"] == 0 and it["rupture_state_taken"] == 0
    fz = doc["fuzz"]
    assert fz["nominal_after"]
    for name, r in fz["keys"].items():
        assert r["payloads"] == 1000 and r["crashes"] == 0 and r["actuations"] == 0, name
        rejects = sum(r["rejects_by_reason"].values())
        if name.endswith("/status"):  # a status request reads no payload
            assert rejects == 0, name
        elif not r["identity_allowed"]:  # nobody may ask: the router drops every payload
            assert name == "model_store/snapshot" and rejects == 0, name
        else:
            assert rejects > 0, name
    h = doc["hostile"]
    assert h["steps"] > 300 and h["twin_steps"] > 300, h
    assert h["limit_violations"] == 0, h
    # the motion such commands force draws anomalies and pull tests ((c): the wires they pay
    # out are held taut for the pull), so the system is not asked to be nominal right after
    # them; no muscle may be declared broken
    assert h["false_rupture_states"] == [] and h["verdicts"]["a"] == h["verdicts"]["b"] == 0, h
    assert set(h["clips"]) >= {"range", "rate"}
    saved = json.loads((tmp_path / "chaos.json").read_text())
    assert saved["kills"] == kills
    report = (tmp_path / "report.md").read_text()
    assert all(f"| {t} |" in report for t in TARGETS)
    assert (tmp_path / "kills.png").stat().st_size > 10_000
