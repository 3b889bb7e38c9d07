"""The greedy accept/reject loop on a synthetic linear engine (each candidate one regressor)."""

from __future__ import annotations

import numpy as np

from sim_plant.gap.select import (
    Candidate,
    FitResult,
    Rules,
    Screened,
    greedy,
    judge,
    rank_screen,
)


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

    def screen_chi2(self, model: FitResult) -> float:
        return model.train_chi2

    def screen(self, current: FitResult, candidate: Candidate) -> Screened:
        return Screened(self._score((*current.candidates, candidate)).train_chi2)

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


def test_the_screen_fits_the_best_and_close_runners_up_only() -> None:
    scores = {Candidate(k): Screened(v) for k, v in {"a": 10, "b": 50, "c": 95, "d": 20}.items()}
    rows = rank_screen(100.0, scores, Rules(shortlist=4), 0)
    assert [r.candidate.key for r in rows] == ["a", "d", "b", "c"]
    assert [r.fitted for r in rows] == [True, True, True, False]
    assert rows[1].of_best == 80 / 90 and rows[0].drop == 0.9
    assert "< 10%" in rows[3].why
    short = rank_screen(100.0, scores, Rules(shortlist=2), 0)
    assert [r.fitted for r in short] == [True, True, False, False]
    assert "only the best 2" in short[2].why


def test_a_fit_at_the_floor_stops_fits_of_clearly_worse_screens() -> None:
    eng = LinearEngine({"c": 2.0}, seed=6)
    sel = greedy(eng, _library(), Rules(shortlist=5, screen_cut=0.0))
    assert _names(sel) == ["c"]
    assert [t.candidate.key for t in sel.trials] == ["c"]
    skipped = [r for r in sel.screens[0] if not r.fitted]
    assert len(skipped) == 4 and all("noise floor" in r.why for r in skipped)


def test_an_effect_the_joint_refit_left_redundant_is_pruned_and_a_needed_pair_kept() -> None:
    from sim_plant.gap.select import prune

    eng = LinearEngine({"c": 3.0}, seed=9)
    taken = eng.fit((Candidate("d"), Candidate("c")), None)  # d taken first, then c
    kept, pruned = prune(eng, taken, Rules())
    assert pruned == ["d"] and [c.key for c in kept.candidates] == ["c"]
    pair = LinearEngine({"b": 1.5, "e": 0.8}, seed=1)
    both = pair.fit((Candidate("b"), Candidate("e")), None)
    kept, pruned = prune(pair, both, Rules())
    assert pruned == [] and kept is both
