"""The greedy accept/reject loop on a synthetic linear engine (each candidate one regressor)."""

from __future__ import annotations

import numpy as np

from sim_plant.gap.select import Candidate, FitResult, Rules, greedy, judge


class LinearEngine:
    """y = Σ β_c x_c + noise; a candidate is one regressor column, bounded to [0, upper]."""

    def __init__(self, beta: dict[str, float], seed: int = 0, upper: float = 10.0) -> None:
        rng = np.random.default_rng(seed)
        self.keys = ["a", "b", "c", "d", "e"]
        n = 2000
        self.X = {k: rng.normal(size=n) for k in self.keys}
        y = rng.normal(size=n)
        for k, v in beta.items():
            y = y + v * self.X[k]
        self.y = y
        self.train = np.arange(n) < 1400
        self.upper = upper

    def _score(self, cands: tuple[Candidate, ...]) -> FitResult:
        cols = [self.X[c.effect] for c in cands]
        A = np.stack(cols, axis=1) if cols else np.zeros((len(self.y), 0))
        tr = self.train
        coef = np.linalg.lstsq(A[tr], self.y[tr], rcond=None)[0] if cols else np.zeros(0)
        clipped = np.clip(coef, 0.0, self.upper)
        r = self.y - A @ clipped
        cov = np.linalg.inv(A[tr].T @ A[tr]) if cols else np.zeros((0, 0))
        ci = 1.96 * np.sqrt(np.diag(cov))
        params = {c.key: {"beta": float(v)} for c, v in zip(cands, clipped, strict=True)}
        cis = {c.key: {"beta": float(v)} for c, v in zip(cands, ci, strict=True)}
        at_bound = [
            c.key for c, v in zip(cands, clipped, strict=True) if v <= 0.0 or v >= self.upper
        ]
        insig = [c.key for c, v, w in zip(cands, clipped, ci, strict=True) if abs(v) < w]
        return FitResult(
            cands,
            params,
            cis,
            float(np.sum(r[tr] ** 2)),
            int(tr.sum()),
            float(np.mean(r[~tr] ** 2)),
            at_bound,
            insig,
        )

    def baseline(self) -> FitResult:
        return self._score(())

    def screen(self, current: FitResult, candidate: Candidate) -> float:
        return self._score((*current.candidates, candidate)).train_chi2

    def fit(self, candidates: tuple[Candidate, ...], warm: FitResult | None) -> FitResult:
        return self._score(candidates)


def _library() -> list[Candidate]:
    return [Candidate(k) for k in ["a", "b", "c", "d", "e"]]


def _names(sel) -> list[str]:
    return sorted(c.key for c in sel.final.candidates)


def test_single_effect_is_named_with_its_value() -> None:
    sel = greedy(LinearEngine({"c": 2.0}), _library())
    assert sel.verdict == "effects"
    assert _names(sel) == ["c"]
    assert abs(sel.final.params["c"]["beta"] - 2.0) < 0.1
    assert sel.final.held_chi2n < 1.15


def test_two_effects_are_both_named_after_a_joint_refit() -> None:
    sel = greedy(LinearEngine({"b": 1.5, "e": 0.8}, seed=1), _library())
    assert _names(sel) == ["b", "e"]
    assert abs(sel.final.params["e"]["beta"] - 0.8) < 0.1


def test_no_effect_gives_none() -> None:
    sel = greedy(LinearEngine({}, seed=2), _library())
    assert sel.verdict == "none"
    assert sel.final.candidates == ()


def test_effect_outside_the_library_is_unexplained() -> None:
    eng = LinearEngine({}, seed=3)
    eng.y = eng.y + 3.0 * np.sin(np.arange(len(eng.y)) * 0.01)
    sel = greedy(eng, _library())
    assert sel.verdict == "unexplained"


def test_a_fit_at_its_bound_is_rejected() -> None:
    eng = LinearEngine({"a": 20.0}, seed=4, upper=10.0)
    sel = greedy(eng, _library(), Rules(max_effects=1))
    trial = next(t for t in sel.trials if t.candidate.key == "a")
    assert any("bound" in r for r in trial.reasons)
    assert "a" not in _names(sel)


def test_judge_requires_a_clear_held_out_drop() -> None:
    eng = LinearEngine({"d": 1.0}, seed=5)
    base = eng.baseline()
    good = eng.fit((Candidate("d"),), None)
    assert judge(base, good, Rules()) == []
    fake = FitResult(
        good.candidates, good.params, good.ci, good.train_chi2, good.n_train, base.held_chi2n * 0.99
    )
    assert any("clear drop" in r for r in judge(base, fake, Rules()))
    inf = FitResult(
        good.candidates,
        good.params,
        {"d": {"beta": float("inf")}},
        good.train_chi2,
        good.n_train,
        good.held_chi2n,
    )
    assert any("finite" in r for r in judge(base, inf, Rules()))
