"""Look-alikes: candidates that fit the measured data as well as (or, judged as the verdict
judges, as much to the noise floor as) the effect taken are named with what separates them; a
stand-in that only reaches the search's floor is not one. ``gap record --program separate:A,B``
records data on which a second find tells them apart."""

from __future__ import annotations

import re
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from typer.testing import CliRunner

from cli.gap import app
from schemas.robots import load_robot
from sim_plant.effects import make_effect
from sim_plant.gap.data import read_measured
from sim_plant.gap.excitation import ExcitationConfig
from sim_plant.gap.find import _look_alikes, find
from sim_plant.gap.library import separating_program, separation
from sim_plant.gap.select import Candidate, Rules, greedy
from tests.gap.test_select import LinearEngine

SHORT = ExcitationConfig(trajectories=4, moves_per_trajectory=2)
# a 10 % longer forearm and a payload at the hand both add gravity torque in sin(theta)
PAIR = ("link_length", "payload_mass")


def _effect(key: str) -> str:
    return key.split("#")[0].split("@")[0]


def _alike(doc: dict[str, Any], a: str, b: str) -> list[dict[str, Any]]:
    return [x for x in doc["look_alikes"] if {_effect(x["taken"]), _effect(x["alike"])} == {a, b}]


def test_a_second_fit_at_the_floor_is_a_look_alike_not_a_silent_runner_up() -> None:
    eng = LinearEngine({"c": 3.0}, seed=7)
    rng = np.random.default_rng(70)
    # almost the same regressor: its fit ends 1.2 % above the taken one's, within the verdict's
    # floor (a regressor four times further off leaves 1.25, a stand-in, not a look-alike)
    eng.X["d"] = eng.X["c"] + 0.06 * rng.normal(size=len(eng.y))
    sel = greedy(eng, [Candidate(k) for k in eng.keys], Rules())
    assert sel.verdict == "effects" and [c.key for c in sel.final.candidates] == ["c"]
    d = next(t for t in sel.trials if t.candidate.key == "d")
    assert d.passed and d.fit.held_chi2n > 1.01 * sel.final.held_chi2n  # not a 1 % tie
    assert sel.ties["c"] == [] and sel.alikes["c"] == ["d"]
    # a clearly worse fit is not a look-alike: "b" was never fitted or did not reach the floor
    assert "b" not in sel.alikes["c"]
    out = _look_alikes(sel, [], ())
    assert [(x["taken"], x["alike"], x["kind"]) for x in out] == [("c", "d", "at_floor")]
    assert out[0]["program"] == "separate:c,d"


def test_an_excluded_known_look_alike_is_named_and_slack_has_no_program() -> None:
    sel = greedy(LinearEngine({}, seed=8), [Candidate("a")])
    effects = [{"name": "link_length", "params": {"scale": 0.9}},
               {"name": "encoder_offset", "params": {"offset_mm": -4.0},
                "equivalent": [{"name": "slack", "params": {"slack_mm": 4.0}}]}]  # fmt: skip
    out = _look_alikes(sel, effects, ("link_mass", "slack"))
    kinds = {(x["taken"], x["alike"]): x for x in out}
    assert kinds[("link_length", "link_mass")]["kind"] == "excluded"
    assert kinds[("link_length", "link_mass")]["program"] == "separate:link_length,link_mass"
    # slack is the exact equivalent (named once, as such), and nothing of this kind separates it
    assert kinds[("encoder_offset", "slack")]["kind"] == "exact"
    assert kinds[("encoder_offset", "slack")]["program"] is None
    assert len(out) == 2


@pytest.fixture(scope="module")
def longer_forearm() -> dict[str, Any]:
    elbow = load_robot("elbow1")
    m = record_short(elbow)
    return find(elbow, m, only=PAIR)


def record_short(elbow: Any) -> Any:
    from sim_plant.gap.record import record

    return record(elbow, [make_effect("link_length", scale=1.1)], seed=100, config=SHORT)


@pytest.mark.slow
def test_a_payload_mimics_a_longer_forearm_only_down_to_the_searchs_floor(longer_forearm) -> None:
    doc = longer_forearm
    assert doc["verdict"] == "effects"
    assert [e["name"] for e in doc["effects"]] == ["link_length"]
    # the payload passes every test and reaches the search's floor, but leaves a gap above the
    # verdict's: alone it would be a stand-in ("unexplained"), so it is not a look-alike
    (payload,) = [t for t in doc["trials"] if t["candidate"] == "payload_mass"]
    assert not payload["rejected_because"]
    assert doc["verdict_floor"] < payload["held_out_chi2n"] <= 1.5
    assert doc["held_out_gap_after"] <= doc["verdict_floor"]
    assert not _alike(doc, *PAIR), doc["look_alikes"]
    assert "inertia" in separation(*PAIR)


@pytest.mark.slow
def test_the_separating_program_tells_them_apart(longer_forearm, tmp_path: Path) -> None:
    program = separating_program(*PAIR)
    assert program == "separate:link_length,payload_mass"
    out = tmp_path / "sep.mcap"
    res = CliRunner().invoke(app, ["record", "--robot", "elbow1", "--effect",
                                   "link_length:scale=1.1", "--seed", "100", "--program", program,
                                   "--out", str(out)])  # fmt: skip
    assert res.exit_code == 0, res.output
    elbow = load_robot("elbow1")
    m = read_measured(out, elbow)
    assert m.meta["program"] == program
    doc = find(elbow, m, only=PAIR)
    assert doc["verdict"] == "effects"
    assert [e["name"] for e in doc["effects"]] == ["link_length"]
    assert abs(doc["effects"][0]["params"]["scale"] - 1.1) < 0.01
    assert not _alike(doc, *PAIR), doc["look_alikes"]
    # the payload is no longer at the floor on this data (fitted or screened out)
    payload = [t for t in doc["trials"] if t["candidate"] == "payload_mass"]
    assert all(t["held_out_chi2n"] > 1.5 for t in payload)


def test_no_program_is_recorded_for_what_no_recording_separates(tmp_path: Path) -> None:
    res = CliRunner().invoke(app, ["record", "--robot", "elbow1", "--out",
                                   str(tmp_path / "x.mcap"), "--program",
                                   "separate:encoder_offset,slack"])  # fmt: skip
    assert res.exit_code == 2 and not (tmp_path / "x.mcap").exists()
    text = re.sub(r"[\s│╭╮╰╯─]+", " ", res.output)
    assert "no recording of this kind separates encoder_offset and slack" in text


@pytest.mark.slow
def test_hidden_slack_is_taken_as_an_encoder_offset_and_named_as_its_exact_look_alike() -> None:
    from sim_plant.gap.record import record

    elbow = load_robot("elbow1")
    m = record(elbow, [make_effect("slack", muscle=3, slack_mm=4.0)], seed=101, config=SHORT)
    doc = find(elbow, m, only=("encoder_offset",))
    assert doc["verdict"] == "effects"
    (e,) = doc["effects"]
    assert e["name"] == "encoder_offset" and e["muscle"] == 3
    assert abs(e["params"]["offset_mm"] + 4.0) < 0.4
    (la,) = _alike(doc, "encoder_offset", "slack")
    assert la["kind"] == "exact" and la["program"] is None
    assert "no recording of this kind separates them" in la["separate_by"]
