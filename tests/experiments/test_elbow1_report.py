"""The report's "How it was run" notes follow the options the seeds ran with."""

from __future__ import annotations

from experiments.report import ELBOW1_F_BIAS_N, _notes

BASE = {
    "anchor": {"kind": "none", "theta_rad": [], "l_mm": []},
    "carried_samples": [0],
    "a_prime_start": "reading",
}


def test_notes_name_the_tension_terms_and_the_rupture_hold() -> None:
    plain = _notes({**BASE, "tension_floor": "zero", "rupture_hold_mm": None})
    assert "w1‖f‖ (`--tension-floor zero`)" in plain
    assert "stays at its value at the rupture" in plain
    held = _notes({**BASE, "tension_floor": "bias", "rupture_hold_mm": 100.0})
    assert "w1‖f − f_bias‖ (`--tension-floor bias`" in held
    assert "stays at 100 mm." in held and "at its value" not in held
    assert "--tension-bound" not in held
    bound = _notes({**BASE, "tension_bound": "bias"})
    assert "No planned tension under f_bias" in bound and "`--tension-bound bias`" in bound
    # results written before these options were recorded read as the defaults
    assert _notes(BASE) == plain


def test_notes_name_the_bias() -> None:
    own = _notes(BASE)
    assert f"f_bias = {ELBOW1_F_BIAS_N:g} N (elbow1's)." in own and "--f-bias-n" not in own
    assert "f_bias = 3 N (`--f-bias-n`" in _notes({**BASE, "f_bias_n": 3.0})
