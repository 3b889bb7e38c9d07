"""The candidate library: selector values as candidates of their own, and effects that are the
same in every sensor channel declared as equivalents instead of being fitted twice."""

from __future__ import annotations

import numpy as np
import pytest

from schemas.robots import load_robot
from sim_plant.effects import make_effect
from sim_plant.gap import suite
from sim_plant.gap.engine import build_effects
from sim_plant.gap.excitation import ExcitationConfig
from sim_plant.gap.library import (
    equivalents,
    library,
    route_friction_as_joint_friction,
    selector_choices,
)
from sim_plant.gap.model_file import effects_from
from sim_plant.gap.record import record
from sim_plant.gap.report import effect_entries, model_document
from sim_plant.gap.select import Candidate
from sim_plant.plant import SimPlant


def test_every_joint_wrap_and_link_of_arm5_is_a_candidate() -> None:
    keys = {c.key for c in library(load_robot("arm5"))}
    for j in range(1, 6):
        assert f"joint_friction@joint={j}" in keys and f"joint_damping@joint={j}" in keys
    assert {f"wrap_radius@wrap={w}" for w in range(1, 5)} <= keys
    assert {"joint_friction", "wrap_radius", "payload_mass"} <= keys  # the default parts too
    # the upper arm holds a payload; the gimbal bodies between the shoulder hinges do not
    assert selector_choices(load_robot("arm5"), "payload_mass") == ("body", [4])


def test_a_single_joint_or_wrap_gives_no_extra_candidates() -> None:
    elbow = load_robot("elbow1")
    assert selector_choices(elbow, "joint_friction") is None
    assert selector_choices(elbow, "wrap_radius") is None
    assert selector_choices(elbow, "encoder_offset") is None
    assert not any(c.selector in ("joint", "wrap", "body") for c in library(elbow))
    # a route point is always a placement of its own: every point of every muscle
    points = sorted(c.key for c in library(elbow) if c.effect == "attachment_offset")
    assert points == [f"attachment_offset#{m}@point={k}" for m in (1, 2, 3) for k in (1, 2)]


def test_a_selected_candidate_acts_on_its_joint_only() -> None:
    arm5 = load_robot("arm5")
    c = Candidate("joint_damping", selector="joint", at=3)
    assert c.key == "joint_damping@joint=3" and c.where == {"joint": 3}
    effects = build_effects((c,), {c.key: {"damping_nms_per_rad": 0.7}})
    plant, nominal = SimPlant(arm5, effects=effects), SimPlant(arm5)
    extra = plant.model.dof_damping - nominal.model.dof_damping
    dof = plant.ids.joint_dof
    np.testing.assert_allclose(extra[dof], [0.0, 0.0, 0.7, 0.0, 0.0])
    # the model file keeps the selector, so the corrected twin puts the effect where it was found
    entries = effect_entries((c,), {c.key: {"damping_nms_per_rad": 0.7}})
    assert entries[0]["where"] == {"joint": 3}
    doc = model_document(arm5, entries)
    (eff,) = effects_from(doc["effects"], arm5)
    assert eff.params.joint == 3  # type: ignore[attr-defined]


def test_slack_is_an_encoder_offset_in_every_channel() -> None:
    elbow = load_robot("elbow1")
    cfg = ExcitationConfig(trajectories=2, moves_per_trajectory=1)
    slack = record(elbow, [make_effect("slack", muscle=2, slack_mm=4.0)], seed=5, config=cfg)
    offset = record(elbow, [make_effect("encoder_offset", muscle=2, offset_mm=-4.0)], 5, config=cfg)
    nominal = record(elbow, [], seed=5, config=cfg)
    np.testing.assert_allclose(slack.values(), offset.values(), atol=1e-8)
    assert np.abs(slack.values() - nominal.values()).max() > 1.0
    assert "slack" not in {c.effect for c in library(elbow)}


@pytest.mark.parametrize(("offset", "named"), [(-4.0, [("slack", 4.0)]), (4.0, [])])
def test_a_fitted_offset_reports_slack_only_where_slack_can_be(offset, named) -> None:
    got = equivalents("encoder_offset", {"offset_mm": offset})
    assert [(e["name"], e["params"]["slack_mm"]) for e in got] == named


def test_temperature_drift_is_tried_only_with_a_temperature_channel() -> None:
    elbow = load_robot("elbow1")
    assert "temperature_drift" not in {c.effect for c in library(elbow)}
    assert "temperature_drift" in {c.effect for c in library(elbow, inputs={"temperature_c"})}


def test_route_friction_over_a_constant_moment_arm_is_reported_as_joint_friction() -> None:
    elbow = load_robot("elbow1")
    theta = np.linspace(0.3, 2.3, 40)[:, None]
    # the extensor wraps the 30 mm elbow cylinder over the whole range: F r exactly
    same = route_friction_as_joint_friction(elbow, 3, 3.0, theta)
    assert same is not None and same["name"] == "joint_friction"
    assert same["params"]["friction_nm"] == pytest.approx(0.09, rel=1e-6)
    # the flexors' moment arms change with the angle: no exact equivalent
    assert route_friction_as_joint_friction(elbow, 1, 3.0, theta) is None


@pytest.mark.parametrize("robot", ["elbow1", "arm5"])
def test_every_geometry_effect_is_hidden_in_a_pair_with_a_registry_effect(robot: str) -> None:
    spec = load_robot(robot)
    pairs = suite.geometry_pairs(robot, 2)
    assert [c["seed"] for c in pairs] == [100] * 6 + [101] * 6
    for seed in (100, 101):
        hidden = [c["hidden"] for c in pairs if c["seed"] == seed]
        assert sorted(h[0][0] for h in hidden) == sorted(suite.GEOMETRY)
        assert not {h[1][0] for h in hidden} & set(suite.GEOMETRY)
        for case in hidden:
            for name, muscle, params in case:  # each placement is one the twin accepts
                make_effect(name, **({"muscle": muscle} if muscle else {}), **params).check(spec)


def test_the_exclude_pass_leaves_out_equivalents_and_on_request_look_alikes() -> None:
    assert suite.excluded_with("encoder_offset", "elbow1") == ["encoder_offset", "slack"]
    assert suite.excluded_with("payload_mass", "elbow1") == ["payload_mass"]
    # slack is an encoder offset, so it takes the encoder offset's look-alikes with it
    strict = suite.excluded_with("slack", "elbow1", look_alikes=True)
    assert {"attachment_offset", "joint_encoder_offset", "encoder_offset"} <= set(strict)
    assert suite.excluded_with("payload_mass", "elbow1", look_alikes=True) == [
        "link_length", "link_mass", "payload_mass"
    ]  # fmt: skip
    cases = suite.cases("elbow1", 1, ["payload_mass"], exclude_hidden=True,
                        exclude_look_alikes=True)  # fmt: skip
    assert [c["exclude"] for c in cases] == [["link_length", "link_mass", "payload_mass"]]


def test_declared_look_alikes_sit_on_the_same_muscle() -> None:
    from sim_plant.gap.library import declared_alike

    p1, p2 = (
        Candidate("attachment_offset", 3, "point", 1),
        Candidate("attachment_offset", 3, "point", 2),
    )
    assert declared_alike(p1, p2) and declared_alike(p2, p1) and not declared_alike(p1, p1)
    assert declared_alike(p1, Candidate("encoder_offset", 3))
    assert not declared_alike(p1, Candidate("encoder_offset", 2))  # another muscle's offset
    assert not declared_alike(p1, Candidate("attachment_offset", 2, "point", 1))
    assert declared_alike(Candidate("payload_mass"), Candidate("link_length"))
    assert not declared_alike(Candidate("payload_mass"), Candidate("loadcell_bias", 1))
    # two joints' frictions are one effect in two places, but no look-alike by declaration
    assert not declared_alike(Candidate("joint_friction", None, "joint", 1),
                              Candidate("joint_friction", None, "joint", 2))  # fmt: skip
    from sim_plant.gap.library import separating_program, separation

    assert separating_program("attachment_offset", "attachment_offset") is None
    assert "two places" in separation("attachment_offset", "attachment_offset")


def test_a_miss_whose_report_lists_the_truth_as_a_look_alike_is_told_apart() -> None:
    case = {"robot": "elbow1", "seed": 100, "hidden": [("encoder_offset", 2, {"offset_mm": 4.0})]}
    doc = {"look_alikes": [{"taken": "attachment_offset#2@point=1", "alike": "encoder_offset#2",
                            "kind": "tie"}]}  # fmt: skip
    assert suite.truth_as_look_alike(case, doc) == ["encoder_offset#2"]
    assert suite.truth_as_look_alike(case, {"look_alikes": []}) == []


def test_a_point_named_by_its_length_change_only_is_judged_by_that_change() -> None:
    # elbow1's extensor lies on the elbow cylinder over the recorded range: the seed-100 case named
    # its insertion 6.9 mm off across the wire, with the same constant length change
    hidden = {"dx_mm": 4.0, "dy_mm": 0.0, "dz_mm": -15.0, "point": 2}
    case = {"robot": "elbow1", "seed": 100, "hidden": [("attachment_offset", 3, hidden)]}
    across = {"dx_mm": -1.458, "dy_mm": -4.261, "dz_mm": -14.864}
    effect = {"name": "attachment_offset", "muscle": 3, "where": {"point": 2}, "params": across,
              "identified": "length change only"}  # fmt: skip
    theta = np.linspace(0.1, 2.1, 60)[:, None]
    ok, why = suite.judge(case, {"effects": [effect]}, theta)
    assert ok and "length change" in why
    # the same point unmarked, or judged without the recorded postures, is a miss by its place
    assert not suite.judge(case, {"effects": [{**effect, "identified": "yes"}]}, theta)[0]
    assert not suite.judge(case, {"effects": [effect]})[0]
    # a marked point whose length change is off (10 mm short along the wire) is still a miss
    short = {**effect, "params": {"dx_mm": 4.0, "dy_mm": 0.0, "dz_mm": -5.0}}
    ok, why = suite.judge(case, {"effects": [short]}, theta)
    assert not ok and "length change off" in why
