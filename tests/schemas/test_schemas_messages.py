"""Messages: every class has an example, schema names are unique, spec checks catch misfits."""

from __future__ import annotations

import pytest
from pydantic import ValidationError

from schemas import messages as m
from schemas.testing import toy_robot

from .schemas_examples import examples


def test_every_message_has_an_example_and_unique_schema() -> None:
    covered = {type(x) for x in examples(toy_robot())}
    assert covered == set(m.ALL_MESSAGES)
    assert len(m.BY_SCHEMA) == len(m.ALL_MESSAGES)
    assert all(c.SCHEMA.startswith("rmae.") and c.VERSION >= 1 for c in m.ALL_MESSAGES)


def test_examples_pass_their_spec_check(spec) -> None:
    for msg in examples(spec):
        msg.check(spec)


def test_messages_are_frozen_and_closed() -> None:
    frame = examples(toy_robot())[0]
    with pytest.raises(ValidationError):
        frame.seq = 3  # type: ignore[misc]
    with pytest.raises(ValidationError):
        m.SensorFrame.model_validate({**frame.model_dump(), "extra": 1})


@pytest.mark.parametrize(
    "change",
    [
        {"tension_n": [1.0, float("nan"), 2.0]},
        {"length_mm": [1.0, float("inf"), 2.0]},
        {"seq": -1},
        {"seq": "7"},
        {"source": "oracle"},
        {"tension_n": [1.0, 2.0]},  # not the same length as length_mm
    ],
)
def test_sensor_frame_field_rules(change) -> None:
    good = examples(toy_robot())[0].model_dump()
    with pytest.raises(ValidationError):
        m.SensorFrame.model_validate({**good, **change})


@pytest.mark.parametrize(
    ("index", "change", "field"),
    [
        (0, {"theta_rad": [0.0, 0.0]}, "theta_rad"),
        (0, {"theta_rad": [9.0]}, "theta_rad.0"),
        (0, {"tension_n": [0.0, -50.0, 0.0]}, "tension_n.1"),
        (0, {"tension_n": [1e6, 0.0, 0.0]}, "tension_n.0"),
        (0, {"tension_n": [0.0] * 4, "length_mm": [0.0] * 4}, "tension_n"),
        (0, {"robot": "other"}, "robot"),
        (2, {"theta_ref_rad": [3.0]}, "theta_ref_rad.0"),
        (4, {"l_ref_mm": [1.0] * 2}, "l_ref_mm"),
        (4, {"l_ref_mm": [1e5] * 3}, "l_ref_mm.0"),
        (5, {"theta_est_rad": []}, "theta_est_rad"),
        (6, {"flagged": [4]}, "flagged.0"),
        (6, {"d": [0.0] * 4}, "d"),
        (8, {"r": [1, 0], "states": ["intact", "a"], "offsets_mm": [0.0, 0.0]}, "r"),
        (9, {"D": 2}, "D"),
        (20, {"muscles": [0 + 7]}, "muscles.0"),
        (21, {"muscle": 9}, "muscle"),
        (23, {"muscle": 4}, "muscle"),
        (16, {"r": [1, 1]}, "r"),
        (
            17,
            {"snapshots": [{**examples(toy_robot())[16].model_dump(), "r": [1]}]},
            "snapshots.0.r",
        ),
    ],
)
def test_spec_check_names_the_field(index, change, field) -> None:
    spec = toy_robot(1, 3)
    msg = examples(spec)[index]
    bad = type(msg).model_validate({**msg.model_dump(), **change})
    with pytest.raises(m.MessageCheckError) as err:
        bad.check(spec)
    assert err.value.field == field


def test_rupture_state_r_must_agree_with_states() -> None:
    with pytest.raises(ValidationError, match="contradicts"):
        m.RuptureState(
            version=1, t_ns=0, r=[1, 1, 1], states=["intact", "a", "intact"], offsets_mm=[0.0] * 3
        )
    with pytest.raises(ValidationError):
        m.RuptureState(version=1, t_ns=0, r=[1, 2, 1], states=["intact"] * 3, offsets_mm=[0.0] * 3)


def test_model_update_checksum_is_enforced() -> None:
    with pytest.raises(ValidationError, match="sha256"):
        m.ModelUpdate(
            version=1,
            t_ns=0,
            robot="toy",
            D=1,
            M=3,
            r=[1, 1, 1],
            origin="online",
            blob=b"abc",
            sha256=m.ModelUpdate.digest(b"abd"),
        )
