"""The whole gap workflow on the elbow twin with effects hidden from it (short excitation and a
narrowed candidate library keep this suite fast; scripts/bench_gap.py runs the full matrix)."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from schemas.robots import load_robot
from sim_plant.effects import make_effect
from sim_plant.gap.data import read_measured, write_measured
from sim_plant.gap.engine import replay
from sim_plant.gap.excitation import ExcitationConfig
from sim_plant.gap.find import find
from sim_plant.gap.model_file import load_model
from sim_plant.gap.record import record

SHORT = ExcitationConfig(trajectories=4, moves_per_trajectory=2)
LIBRARY = ("payload_mass", "joint_damping", "wrap_radius", "loadcell_gain")


@pytest.fixture(scope="module")
def elbow():
    return load_robot("elbow1")


@pytest.mark.slow
def test_payload_is_named_fitted_and_closes_the_gap(elbow, tmp_path: Path) -> None:
    m = record(elbow, [make_effect("payload_mass", mass_kg=0.4)], seed=11, config=SHORT)
    doc = find(elbow, m, tmp_path, only=LIBRARY, rmae_check=True)
    assert doc["verdict"] == "effects"
    assert [e["name"] for e in doc["effects"]] == ["payload_mass"]
    # the corrected twin is useful: RMAE trained from it estimates θ on the measured robot better
    check = doc["rmae_check"]
    assert check["theta_rmse_corrected_rad"] < 0.8 * check["theta_rmse_nominal_rad"], check
    mass = doc["effects"][0]["params"]["mass_kg"]
    assert abs(mass - 0.4) <= 0.04
    assert 0 < doc["effects"][0]["ci"]["mass_kg"] < 0.04
    assert doc["held_out_gap_after"] <= 1.5
    assert doc["held_out_gap_after"] <= 0.2 * doc["held_out_gap_before"]
    worst = doc["localisation"]["worst_channels"][0]
    assert doc["gap_before"][worst["channel"]] > 10.0
    # the written files: report.json as in the issue, a model the twin loads, a report with plots
    report = json.loads((tmp_path / "report.json").read_text())
    for key in ("verdict", "effects", "gap_before", "gap_after", "held_out_gap_before",
                "held_out_gap_after"):  # fmt: skip
        assert key in report
    assert set(report["gap_before"]) == set(m.channels(elbow))
    # the screen: every candidate scored in round 0, why each was or was not fitted
    first = [r for r in report["screening"] if r["round"] == 0]
    assert len(first) == len(report["screening"]) and first[0]["candidate"] == "payload_mass"
    assert first[0]["fitted"] and "accepted" in first[0]["why"]
    assert {r["candidate"] for r in first if r["fitted"]} == {
        t["candidate"] for t in report["trials"]
    }
    assert all(r["why"] for r in first) and abs(first[0]["estimate"]["mass_kg"] - 0.4) < 0.1
    md = (tmp_path / "report.md").read_text()
    assert "payload_mass" in md and "gap_per_channel.png" in md and "corrected twin" in md
    assert (tmp_path / "gap_per_channel.png").stat().st_size > 1000
    spec, effects = load_model(tmp_path / "model.json")
    assert spec == elbow and effects[0].name == "payload_mass"
    fixed = replay(spec, effects, m, [0])[0]
    nominal = replay(spec, [], m, [0])[0]
    y = m.values()[: len(fixed)]
    assert np.abs(fixed - y)[100:, 0].mean() < 0.3 * np.abs(nominal - y)[100:, 0].mean()


@pytest.mark.slow
def test_no_hidden_effect_gives_none(elbow) -> None:
    m = record(elbow, [], seed=12, config=SHORT)
    doc = find(elbow, m, only=LIBRARY)
    assert doc["verdict"] == "none"
    assert doc["effects"] == []
    assert doc["held_out_gap_before"] < 1.5


@pytest.mark.slow
def test_two_hidden_effects_are_both_named(elbow) -> None:
    hidden = [
        make_effect("joint_damping", damping_nms_per_rad=0.3),
        make_effect("loadcell_bias", muscle=3, bias_n=3.0),
    ]
    m = record(elbow, hidden, seed=13, config=SHORT)
    doc = find(elbow, m, only=("joint_damping", "loadcell_bias", "joint_friction"))
    named = {(e["name"], e.get("muscle")): e["params"] for e in doc["effects"]}
    assert set(named) == {("joint_damping", None), ("loadcell_bias", 3)}
    assert abs(named[("joint_damping", None)]["damping_nms_per_rad"] - 0.3) <= 0.03
    assert abs(named[("loadcell_bias", 3)]["bias_n"] - 3.0) <= 0.3
    assert doc["held_out_gap_after"] <= 1.5


def test_measured_data_round_trips_through_mcap(elbow, tmp_path: Path) -> None:
    m = record(elbow, [], seed=3, config=ExcitationConfig(trajectories=2, moves_per_trajectory=1))
    write_measured(tmp_path / "m.mcap", elbow, m)
    back = read_measured(tmp_path / "m.mcap", elbow)
    assert back.starts == m.starts
    np.testing.assert_allclose(back.values(), m.values())
    np.testing.assert_allclose(back.l_ref_mm, m.l_ref_mm)
    assert back.period_s == pytest.approx(elbow.control.period_s)
    # the session warms up: the temperature channel comes back with the frames
    assert m.temperature_c is not None and m.temperature_c[-1] > m.temperature_c[0] + 3.0
    np.testing.assert_allclose(back.temperature_c, m.temperature_c)
    m.temperature_c = None
    write_measured(tmp_path / "bare.mcap", elbow, m)
    assert read_measured(tmp_path / "bare.mcap", elbow).temperature_c is None


@pytest.mark.slow
def test_temperature_drift_is_named_from_the_temperature_channel(elbow, tmp_path: Path) -> None:
    m = record(elbow, [make_effect("temperature_drift", beta_per_k=-0.015)], seed=14, config=SHORT)
    doc = find(elbow, m, only=("temperature_drift", *LIBRARY))
    assert [e["name"] for e in doc["effects"]] == ["temperature_drift"]
    assert abs(doc["effects"][0]["params"]["beta_per_k"] + 0.015) <= 0.0015
    assert doc["held_out_gap_after"] <= 1.5 and doc["not_tried"] == {}
    # without the channel the drift cannot be put down to temperature, and the report says so
    m.temperature_c = None
    write_measured(tmp_path / "bare.mcap", elbow, m)
    bare = find(
        elbow, read_measured(tmp_path / "bare.mcap", elbow), only=("temperature_drift", *LIBRARY)
    )
    assert "temperature_drift" in bare["not_tried"] and bare["verdict"] != "none"
    assert "temperature_drift" not in {e["name"] for e in bare["effects"]}
