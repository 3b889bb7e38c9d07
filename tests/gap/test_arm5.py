"""The gap workflow on arm5 (5 joints, 10 muscles): effects hidden on one joint, one link and one
muscle are named where they sit. Short excitation, a narrowed library and a short shortlist keep
each case to a few CPU seconds; ``scripts/bench_gap.py --robot arm5`` runs the full library."""

from __future__ import annotations

import pytest

from schemas.robots import load_robot
from sim_plant.effects import make_effect
from sim_plant.gap.excitation import ExcitationConfig
from sim_plant.gap.find import find
from sim_plant.gap.record import record
from sim_plant.gap.select import Rules
from sim_plant.gap.stats import noise_floor
from sim_plant.gap.suite import gap_closed, key, truth_held_chi2n

SHORT = ExcitationConfig(trajectories=3, moves_per_trajectory=2)
NARROW = Rules(shortlist=2, shortlist_later=1, max_effects=2)


@pytest.fixture(scope="module")
def arm5():
    return load_robot("arm5")


def _named(doc) -> dict[str, dict[str, float]]:
    return {key(e["name"], e.get("muscle"), e.get("where")): e["params"] for e in doc["effects"]}


def _run(arm5, hidden: tuple[str, int | None, dict], seed: int, only: tuple[str, ...]) -> tuple:
    name, muscle, params = hidden
    effect = make_effect(name, **({"muscle": muscle} if muscle else {}), **params)
    m = record(arm5, [effect], seed=seed, config=SHORT)
    doc = find(arm5, m, only=only, rules=NARROW)
    truth = truth_held_chi2n(arm5, m, doc, {"hidden": [hidden]})
    return doc, gap_closed(doc["held_out_gap_before"], doc["held_out_gap_after"], truth)


@pytest.mark.slow
@pytest.mark.parametrize(
    ("hidden", "expect", "only"),
    [
        (("joint_friction", None, {"friction_nm": 0.3, "joint": 4}),
         "joint_friction@joint=4", ("joint_friction", "joint_damping")),
        (("payload_mass", None, {"mass_kg": 0.4, "body": 4}),
         "payload_mass@body=4", ("payload_mass",)),
        (("joint_damping", None, {"damping_nms_per_rad": 0.3}),
         "joint_damping", ("joint_damping",)),
        (("loadcell_gain", 7, {"gain": 1.1}), "loadcell_gain#7", ("loadcell_gain",)),
    ],
)  # fmt: skip
def test_the_effect_is_named_where_it_sits(arm5, hidden, expect, only) -> None:
    doc, gap = _run(arm5, hidden, seed=31, only=only)
    named = _named(doc)
    assert doc["verdict"] == "effects" and list(named) == [expect]
    for p, v in hidden[2].items():
        if p not in ("joint", "body"):
            assert abs(named[expect][p] - v) <= 0.1 * abs(v)
    assert gap["at_floor"] and gap["closed"], gap
    # the verdict's floor is this recording's own (σ's error over its rest pairs, 25 channels)
    own = noise_floor(doc["sigma_rest_pairs"], arm5.D + 2 * arm5.M)
    assert doc["noise_floor_own"] == pytest.approx(own)
    assert doc["verdict_floor"] == pytest.approx(min(1.1, own))
    assert doc["held_out_gap_after"] <= doc["verdict_floor"]
