"""The elbow1 report's diagnostics: method A's gain on its previous estimate, and the cut
muscle's share of the plain estimate."""

from __future__ import annotations

import numpy as np
import pytest

import experiments.elbow1 as elbow1
from experiments.elbow1 import a_gain, l_share
from experiments.report import _markdown, aggregate


def test_the_gain_of_a_known_fixed_point_map(monkeypatch: pytest.MonkeyPatch) -> None:
    def fake_a(model, f, l, r, prev):  # 0.7 of the previous estimate, 0.3 from the readings
        return 0.7 * np.asarray(prev) + 0.3 * np.asarray(l)[:, :1]

    monkeypatch.setattr(elbow1, "estimate_a", fake_a)
    rng = np.random.default_rng(0)
    n = 100
    theta = rng.uniform(0.3, 1.5, (n, 1))
    gain = a_gain(None, rng.normal(size=(n, 3)), rng.normal(size=(n, 3)), theta, np.ones(3))
    assert gain == pytest.approx(0.7)


def test_without_a_rupture_method_a_ignores_its_previous_estimate() -> None:
    from rmae import InitParams, train_initial
    from tests.rmae import rmae_standin as standin

    model, _ = train_initial(
        "standin",
        standin.D,
        standin.M,
        standin.sample,
        InitParams(n_samples=2000, epochs=2),
        seed=0,
        show_bar=False,
    )
    theta, f, l = standin.sample(60, np.random.default_rng(1))
    assert a_gain(model, f, l, theta, np.ones(3), every=5) == 0.0
    cut = a_gain(model, f, l, theta, np.array([1.0, 0.0, 1.0]), every=5)
    assert np.isfinite(cut) and cut != 0.0  # the substituted #2 length follows θ_prev


def test_the_report_lists_the_gain_per_cell() -> None:
    from experiments.elbow1 import CELLS

    def seed(g: float) -> dict:
        cells = {c: {"plain": 0.1} for c in CELLS}
        for c in CELLS[2:]:
            cells[c].update(A=0.05, A_prime=0.02)
        ctl = {c: {"without_r": 0.03} for c in CELLS}
        for c in CELLS[2:]:
            ctl[c]["with_r"] = 0.02
        det = {"a": {}, "b": {}, "alarms_during_learning": 0}
        return {
            "estimator": cells,
            "controller": ctl,
            "detection": det,
            "initial_training": {},
            "curves": {},
            "a_gain": {c: g for c in CELLS[2:]},
            "l_share": {c: g / 2 for c in CELLS},
        }

    res = aggregate([seed(0.8), seed(0.6)])
    assert res["a_gain"]["rupture_after_ol_with_r"]["mean"] == pytest.approx(0.7)
    md = _markdown(
        {**res, "anchor": {"kind": "none", "theta_rad": [], "l_mm": []}, "carried_samples": [0, 0]},
        2,
        1.0,
        False,
    )
    assert "- rupture_after_ol_with_r: 0.70 ± 0.10 (0.80, 0.60)" in md
    assert res["l_share"]["no_rupture_before_ol"]["mean"] == pytest.approx(0.35)
    share = md.split("The cut muscle's share")[1]
    assert "- no_rupture_before_ol: 0.35 ± 0.05 (0.40, 0.30)" in share


class _Geo:
    """∂l/∂θ = (10, 20, 30) mm/rad everywhere."""

    def jacobian(self, theta):
        return np.tile(np.array([[10.0], [20.0], [30.0]]), (len(theta), 1, 1))


def test_the_share_of_a_known_linear_estimator(monkeypatch: pytest.MonkeyPatch) -> None:
    # θ_est = Σ_j c_j l_j with c = (0.01, 0.02, 0.01) rad/mm: l_j's share is c_j · G_j
    c = np.array([0.01, 0.02, 0.01])

    def fake_plain(model, f, l):
        return (np.asarray(l) @ c)[:, None]

    monkeypatch.setattr(elbow1, "estimate_plain", fake_plain)
    rng = np.random.default_rng(0)
    n = 100
    theta = rng.uniform(0.3, 1.5, (n, 1))
    f, l = rng.normal(size=(n, 3)), rng.normal(size=(n, 3))
    shares = [l_share(None, _Geo(), f, l, theta, i) for i in range(3)]  # type: ignore[arg-type]
    assert shares == pytest.approx([0.1, 0.4, 0.3])


def test_a_network_that_ignores_a_reading_gives_it_no_share(
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    def fake_plain(model, f, l):  # reads #1 and #3 only
        return (np.asarray(l)[:, [0, 2]] @ np.array([0.02, 0.01]))[:, None]

    monkeypatch.setattr(elbow1, "estimate_plain", fake_plain)
    rng = np.random.default_rng(1)
    theta = rng.uniform(0.3, 1.5, (50, 1))
    f, l = rng.normal(size=(50, 3)), rng.normal(size=(50, 3))
    assert l_share(None, _Geo(), f, l, theta, 1, every=5) == pytest.approx(0.0)  # type: ignore[arg-type]
