"""Geometry in the gap workflow: a moved insertion is named where it sits and corrects the
geometric model; with the effect left out of the library the answer is "unexplained", localised
on the right muscle, and the report says what remains (short recordings, narrowed library)."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from robot.geometry import GeometricModel
from schemas.robots import load_robot
from sim_plant.effects import make_effect
from sim_plant.gap.excitation import ExcitationConfig
from sim_plant.gap.find import find
from sim_plant.gap.model_file import load_model
from sim_plant.gap.record import record

SHORT = ExcitationConfig(trajectories=4, moves_per_trajectory=2)
LIBRARY = ("attachment_offset", "encoder_offset", "stiffness_law", "payload_mass")


@pytest.fixture(scope="module")
def moved():
    elbow = load_robot("elbow1")
    hidden = make_effect("attachment_offset", muscle=1, point=2, dx_mm=4.0, dz_mm=-15.0)
    return elbow, hidden, record(elbow, [hidden], seed=21, config=SHORT)


@pytest.mark.slow
def test_a_moved_insertion_is_named_and_the_model_file_carries_it(moved, tmp_path: Path) -> None:
    elbow, hidden, m = moved
    doc = find(elbow, m, tmp_path, only=LIBRARY)
    assert doc["verdict"] == "effects", doc["remaining"]["line"]
    (e,) = doc["effects"]
    assert (e["name"], e["muscle"], e["where"]) == ("attachment_offset", 1, {"point": 2})
    assert abs(e["params"]["dx_mm"] - 4.0) < 5.0 and abs(e["params"]["dz_mm"] + 15.0) < 5.0
    assert doc["held_out_gap_after"] <= 1.5 < 10 * 1.5 < doc["held_out_gap_before"]
    spec, effects = load_model(tmp_path / "model.json")
    assert effects == [] and spec.muscles[0].points[1] != elbow.muscles[0].points[1]
    theta = np.linspace(0.3, 2.2, 9)[:, None]
    want = GeometricModel(hidden.on_spec(elbow)).lengths_mm(theta)
    np.testing.assert_allclose(GeometricModel(spec).lengths_mm(theta), want, atol=1.0)


@pytest.mark.slow
def test_outside_the_library_it_is_unexplained_and_placed(moved, tmp_path: Path) -> None:
    elbow, _, m = moved
    doc = find(elbow, m, tmp_path, only=LIBRARY, exclude=("attachment_offset",))
    assert doc["verdict"] == "unexplained" and doc["effects"] == []
    left = doc["remaining"]
    assert left["above_floor"] and left["before"]["worst_muscle"] == 1
    assert doc["held_out_gap_after"] > 1.5
    for e in doc["partial"]:  # a misfit model's intervals are widened and say so
        assert "misfit" in e["ci_note"]
    md = (tmp_path / "report.md").read_text()
    assert left["line"] in md and "Remaining gap: held-out chi2/N" in md
    assert "## Where the gap lives" in md and "Verdict: **unexplained**" in md
    model = json.loads((tmp_path / "model.json").read_text())
    assert model.get("partial") is True or not doc["partial"]


@pytest.mark.slow
def test_the_corrected_description_trains_a_better_initial_model(moved) -> None:
    """The RMAE check trains from the geometric model of each description, as the learner
    does: the moved insertion's correction lowers θ's error on the measured rest frames."""
    from sim_plant.gap.useful import rmae_check

    elbow, hidden, m = moved
    check = rmae_check(elbow, [hidden], m, programs=1, epochs=40, geometric_samples=20_000)
    nominal, fixed = (
        check["theta_rmse_geometric_nominal_rad"],
        check["theta_rmse_geometric_corrected_rad"],
    )
    assert fixed < 0.7 * nominal, check
    assert check["geometric_samples"] == 20_000
    # an effect that does not touch the description trains no geometric comparison
    plain = rmae_check(elbow, [make_effect("payload_mass", mass_kg=0.1)], m, programs=1,
                       epochs=5, geometric_samples=1000)  # fmt: skip
    assert "theta_rmse_geometric_nominal_rad" not in plain
