"""The verdict is honest: "effects" only at the noise floor, a partial correction says so, a fit
that never left the edge of its box is flagged, and the report says where the gap remains."""

from __future__ import annotations

import numpy as np
import pytest

from schemas.robots import load_robot
from sim_plant.gap.fit import FreeParam, fit
from sim_plant.gap.remaining import autocorrelation_time, band_excess, remaining
from sim_plant.gap.select import Candidate, Rules, at_floor, at_noise, greedy
from tests.gap.test_select import LinearEngine


@pytest.mark.parametrize(
    ("before", "after", "closed"),
    [(785.0, 258.0, False), (11.8, 1.7, False), (5.0, 2.5, False), (54.0, 9.8, False),
     (25.0, 1.2, True), (25.0, 5.1, False), (3.0, 1.3, True), (3.0, 1.45, False),
     (1.4, 1.08, True), (6.0, 1.25, False)],
)  # fmt: skip
def test_the_floor_criterion_is_the_suites(before: float, after: float, closed: bool) -> None:
    assert at_floor(before, after, Rules()) is closed


def test_a_correction_that_leaves_a_gap_is_partial_and_unexplained() -> None:
    eng = LinearEngine({"c": 2.0}, seed=7)
    # something no candidate holds, on top of the one that is in the library
    eng.y = eng.y + 2.0 * np.sin(np.arange(len(eng.y)) * 0.013)
    sel = greedy(eng, [Candidate(k) for k in "abcde"])
    assert "c" in {c.key for c in sel.final.candidates}
    assert sel.final.held_chi2n > 1.5
    assert sel.verdict == "unexplained" and sel.partial
    full = greedy(LinearEngine({"c": 2.0}, seed=7), [Candidate(k) for k in "abcde"])
    assert full.verdict == "effects" and not full.partial


def test_a_parameter_never_moved_from_its_start_next_to_a_bound_is_flagged() -> None:
    # the data pushes v below 0, the start is put 2 % inside the box and the fit cannot move:
    # the k2_scale case (ended at exactly its start 0.10, bound 0, scale 0.1)
    def residual(p: np.ndarray) -> np.ndarray:
        return np.array([10.0 * (p[0] + 3.0) if p[0] > 0.11 else 0.0, 1.0 + 0.0 * p[0]])

    free = [FreeParam("stiffness_law#1", "k2_scale", 0.0, 5.0, 0.1, 1.0)]
    out = fit(free, residual, [np.array([0.0])])
    assert out.values[0] == pytest.approx(0.1)
    assert any("never moved" in label for label in out.at_bound)


def test_white_noise_has_no_excess_and_a_correlation_time_of_one() -> None:
    rng = np.random.default_rng(0)
    z = [rng.standard_normal(2000) for _ in range(3)]
    assert autocorrelation_time(z) == pytest.approx(1.0, abs=0.15)
    slow = [np.convolve(x, np.ones(50) / np.sqrt(50), mode="same") for x in z]
    assert autocorrelation_time(slow) > 20.0
    shares = band_excess([x + 3.0 * np.sin(np.arange(2000) * 0.02) for x in z], 0.01)
    assert max(shares, key=lambda k: shares[k]).startswith("below 0.5 Hz")


def test_the_remaining_gap_is_placed_on_its_channel_muscle_and_posture() -> None:
    elbow = load_robot("elbow1")
    rng = np.random.default_rng(1)
    channels = ["theta_elbow", "f_1", "f_2", "f_3", "l_1", "l_2", "l_3"]
    sigma = np.array([0.002, 0.5, 0.5, 0.5, 0.1, 0.1, 0.1])
    res, theta = [], []
    for _ in range(2):
        q = np.linspace(0.2, 2.2, 800)[:, None]
        r = rng.standard_normal((800, 7)) * sigma
        r[:, 4] += 2.0 * (q[:, 0] < 0.7)  # l_1 off by 2 mm at small elbow angles
        res.append(r)
        theta.append(q)
    left = remaining(elbow, res, sigma, channels, theta, 0.01, 50.0, 1.5)
    assert left["channel"] == "l_1" and left["muscle"] == 1 and left["worst_muscle"] == 1
    assert left["worst_posture"]["to_deg"] < 45.0
    assert left["above_floor"] and "l_1" in left["line"] and "muscle #1" in left["line"]
    assert left["autocorrelation_time"] > 5.0


def _stand_in() -> LinearEngine:
    """The missing effect is "d" (left out of the library); "c" is its stand-in: nearly the same
    regressor, so fitting it leaves a gap above the noise but within the search's floor."""
    eng = LinearEngine({"d": 3.0}, seed=11)
    rng = np.random.default_rng(110)
    eng.X["c"] = eng.X["d"] + 0.18 * rng.normal(size=len(eng.y))
    return eng


def test_a_stand_in_above_the_noise_is_unexplained_and_listed_as_partial() -> None:
    sel = greedy(_stand_in(), [Candidate(k) for k in "abce"])
    assert [c.key for c in sel.final.candidates] == ["c"]
    after = sel.final.held_chi2n
    assert 1.2 < after < 1.4  # within the search's floor: the search stops there
    assert at_floor(sel.baseline.held_chi2n, after, Rules())
    assert not at_noise(sel.baseline.held_chi2n, after, Rules())
    assert sel.verdict == "unexplained" and sel.partial
    assert sel.alikes["c"] == []  # nothing reached the verdict's floor, so no look-alike either
    # a user who loosens the floor (noise that is not white) gets the stand-in as the answer
    loose = greedy(_stand_in(), [Candidate(k) for k in "abce"], Rules(verdict_floor=1.5))
    assert loose.verdict == "effects" and not loose.partial


def test_a_true_fix_at_the_noise_is_effects() -> None:
    eng = LinearEngine({"d": 3.0}, seed=11)
    # the noise a few % above the σ the fit assumes (as the σ estimate from rest frames can be)
    eng.y = eng.y + 0.3 * np.sin(np.arange(len(eng.y)) * 0.7)
    sel = greedy(eng, [Candidate(k) for k in "abcde"])
    assert [c.key for c in sel.final.candidates] == ["d"]
    assert 1.02 < sel.final.held_chi2n <= 1.06
    assert sel.verdict == "effects" and not sel.partial


@pytest.mark.parametrize(("after", "ok"), [(1.04, True), (1.1, True), (1.12, False), (1.28, False)])
def test_the_verdicts_floor_is_the_noise_within_the_sigma_error(after: float, ok: bool) -> None:
    assert at_noise(25.0, after, Rules()) is ok
    assert at_noise(25.0, after, Rules(verdict_floor=1.5)) is (after <= 0.2 * 25.0)


def test_the_backward_step_runs_only_on_a_correction_at_the_noise(monkeypatch) -> None:
    from sim_plant.gap import select

    calls = []
    real = select.prune

    def spy(engine, current, rules):
        calls.append([c.key for c in current.candidates])
        return real(engine, current, rules)

    monkeypatch.setattr(select, "prune", spy)
    partial = greedy(_stand_in(), [Candidate(k) for k in "abce"])
    assert partial.verdict == "unexplained" and calls == []
    eng = LinearEngine({"d": 3.0}, seed=11)
    named = greedy(eng, [Candidate(k) for k in "abcde"])
    assert named.verdict == "effects" and calls == [["d"]]


def test_a_stand_in_screened_first_does_not_keep_the_truth_from_being_fitted() -> None:
    class Misranked(LinearEngine):
        """The screen puts the stand-in "c" well ahead of the truth "d" (as a secant far from
        its probe can): the fits must still get to "d"."""

        def screen(self, current, candidate):
            out = super().screen(current, candidate)
            if candidate.key == "d":
                out.chi2 = 1.5 * super().screen(current, Candidate("c")).chi2
            return out

    eng = Misranked({"d": 3.0}, seed=11)
    eng.X["c"] = _stand_in().X["c"]
    sel = greedy(eng, [Candidate(k) for k in "abcde"])
    first = sel.screens[0]
    assert [r.candidate.key for r in first[:2]] == ["c", "d"] and first[1].fitted
    assert [c.key for c in sel.final.candidates] == ["d"] and sel.verdict == "effects"


def test_a_declared_look_alike_of_a_fit_at_the_noise_is_fitted_whatever_it_screened() -> None:
    class Twins(LinearEngine):
        """ "e" is the very regressor of the truth "d" but screens 1.5x worse."""

        def screen(self, current, candidate):
            out = super().screen(current, candidate)
            if candidate.key == "e":
                out.chi2 = 1.5 * super().screen(current, Candidate("d")).chi2
            return out

    def make() -> Twins:
        eng = Twins({"d": 3.0}, seed=11)
        eng.X["e"] = eng.X["d"].copy()
        return eng

    lib = [Candidate(k) for k in "abcde"]
    plain = greedy(make(), lib)
    assert [t.candidate.key for t in plain.trials] == ["d"] and plain.ties["d"] == []
    told = greedy(make(), lib, related=lambda a, b: {a.key, b.key} == {"d", "e"})
    assert [t.candidate.key for t in told.trials] == ["d", "e"]
    assert told.ties["d"] == ["e"] and told.verdict == "effects"


def test_an_accepted_stand_in_pushed_to_its_bound_is_replaced_by_the_truth() -> None:
    class FirstScreenMisled(LinearEngine):
        """The first screen puts the truth "d" behind its stand-in "c"; the second sees what d
        can do (a screen holds the accepted effects where they are, as the twin's does)."""

        def screen(self, current, candidate):
            out = super().screen(current, candidate)
            if candidate.key == "d" and not current.candidates:
                out.chi2 = 2.0 * super().screen(current, Candidate("c")).chi2
            elif candidate.key == "d":
                out.chi2 = self._score((candidate,)).train_chi2
            return out

    # y = 3 d - 0.3 n (+ noise); the stand-in c = d + 0.18 n is taken first (alone: 2.85 c).
    # With d added the joint fit wants c at -1.7, below its bound 0: that trial is rejected at
    # the bound, and d refitted in c's place passes
    eng = FirstScreenMisled({"d": 3.0}, seed=11)
    n = np.random.default_rng(5).normal(size=len(eng.y))
    eng.y = eng.y - 0.3 * n
    eng.X["c"] = eng.X["d"] + 0.18 * n
    sel = greedy(eng, [Candidate(k) for k in "abcde"], Rules(shortlist=1))
    story = [(t.round, t.candidate.key, t.reasons, t.dropped) for t in sel.trials]
    assert [c.key for c in sel.final.candidates] == ["d"], story
    taken = next(t for t in sel.trials if t.round == 1 and t.candidate.key == "d")
    assert taken.dropped == ["c"] and taken.passed, story
    assert sel.accepted == ["c", "d"]


def test_a_look_alike_that_lost_before_the_second_effect_came_is_checked_again() -> None:
    # y = 3 d + 2 b; e = d + 0.3 b. With b missing, e fits better than d (it carries part of
    # b) and is taken; with b in, e + b and d + b span the same columns: the same fit
    def make() -> LinearEngine:
        eng = LinearEngine({"d": 3.0, "b": 2.0}, seed=3)
        eng.X["e"] = eng.X["d"] + 0.3 * eng.X["b"]
        return eng

    lib = [Candidate(k) for k in "abcde"]
    plain = greedy(make(), lib)
    assert [c.key for c in plain.final.candidates] == ["e", "b"] and plain.ties["e"] == []
    told = greedy(make(), lib, related=lambda a, b: {a.key, b.key} == {"d", "e"})
    assert told.verdict == "effects" and told.ties["e"] == ["d"] and told.swapped == []


def test_a_look_alike_better_with_everything_in_takes_the_place() -> None:
    eng = LinearEngine({"d": 3.0, "b": 2.0}, seed=3)
    z = np.random.default_rng(8).normal(size=len(eng.y))
    eng.X["e"] = eng.X["d"] + 0.3 * eng.X["b"] + 0.1 * z  # e + b leaves 0.3 z unexplained
    sel = greedy(eng, [Candidate(k) for k in "abcde"],
                 related=lambda a, b: {a.key, b.key} == {"d", "e"})  # fmt: skip
    story = [(t.round, t.candidate.key, round(t.fit.held_chi2n, 3)) for t in sel.trials]
    assert sel.trials[0].candidate.key == "e", story
    assert sel.swapped == [("e", "d")], story
    assert sorted(c.key for c in sel.final.candidates) == ["b", "d"] and sel.verdict == "effects"


def _two_stand_ins(extra: float = 0.0) -> LinearEngine:
    """y = 3 d + 2 b (+ ``extra`` w); a = d + 0.4 b + 0.3 w and c = -w together span d: the
    greedy takes a (it carries part of b), then c, then b, one a round."""
    eng = LinearEngine({"d": 3.0, "b": 2.0}, seed=3)
    w = np.random.default_rng(8).normal(size=len(eng.y))
    eng.X["a"] = eng.X["d"] + 0.4 * eng.X["b"] + 0.3 * w
    eng.X["c"] = -w
    eng.y = eng.y - extra * w
    return eng


def _alike_of_d(a: Candidate, b: Candidate) -> bool:
    return {a.key, b.key} in ({"a", "d"}, {"c", "d"})


def test_two_stand_ins_give_way_to_the_one_they_imitate() -> None:
    lib = [Candidate(k) for k in "abcde"]
    plain = greedy(_two_stand_ins(), lib)
    assert plain.accepted == ["a", "c", "b"] and plain.merged == []
    sel = greedy(_two_stand_ins(), lib, related=_alike_of_d)
    assert sorted(c.key for c in sel.final.candidates) == ["b", "d"] and sel.verdict == "effects"
    [(pair, one, h_pair, h_one)] = sel.merged
    assert (pair, one) == ("a+c", "d") and h_one <= h_pair * 1.01
    assert "a" not in sel.ties and "c" not in sel.alikes
    assert sel.final.params["d"]["beta"] == pytest.approx(3.0, abs=0.1)


def test_a_pair_that_fits_measurably_better_than_the_one_is_kept() -> None:
    # the data holds a part of w that d cannot carry: a + c + b is the better model
    sel = greedy(_two_stand_ins(extra=0.3), [Candidate(k) for k in "abcde"], related=_alike_of_d)
    assert sel.merged == [] and sorted(c.key for c in sel.final.candidates) == ["a", "b", "c"]


def test_a_merge_is_reported_as_a_two_for_one_look_alike() -> None:
    from sim_plant.gap.find import _look_alikes

    sel = greedy(_two_stand_ins(), [Candidate(k) for k in "abcde"], related=_alike_of_d)
    [entry] = [x for x in _look_alikes(sel, [], ()) if x["kind"] == "two_for_one"]
    assert entry["taken"] == "d" and entry["alike"] == "a+c"
    assert entry["program"] == "separate:d,a" and entry["separate_by"]
    h_one, h_pair = entry["held_out_chi2n"]
    assert h_one == sel.final.held_chi2n and h_pair == sel.merged[0][2]


def test_a_look_alike_that_screens_the_same_is_not_fitted_again_below_the_noise() -> None:
    def make() -> LinearEngine:
        # d explains part of y; what is left is outside the library, so no fit reaches the noise
        eng = LinearEngine({"d": 1.0}, seed=11)
        eng.y = eng.y + 2.0 * np.sin(np.arange(len(eng.y)) * 0.013)
        z = np.random.default_rng(4).normal(size=len(eng.y))
        eng.X["e"] = eng.X["d"] + 0.01 * z  # the screen cannot tell e from d
        return eng

    lib = [Candidate(k) for k in "abcde"]
    plain = greedy(make(), lib)
    assert {"d", "e"} <= {t.candidate.key for t in plain.trials if t.round == 0}
    told = greedy(make(), lib, related=lambda a, b: {a.key, b.key} == {"d", "e"})
    assert told.verdict == "unexplained"
    first = {r.candidate.key: r for r in told.screens[0]}
    fitted = [t.candidate.key for t in told.trials if t.round == 0]
    skipped = "e" if "d" in fitted else "d"
    assert skipped not in fitted and "look-alike" in first[skipped].why


def test_a_point_that_ties_with_an_encoder_offset_is_marked_length_change_only() -> None:
    from types import SimpleNamespace

    from sim_plant.gap.find import _mark_length_only

    point, other = Candidate("attachment_offset", 3, "point", 2), Candidate("payload_mass")
    ties = {point.key: ["attachment_offset#3@point=1", "encoder_offset#3"]}
    sel = SimpleNamespace(final=SimpleNamespace(candidates=(point, other)), ties=ties)
    effects = [{"name": "attachment_offset", "ci": {}}, {"name": "payload_mass", "ci": {}}]
    _mark_length_only(sel, effects)  # type: ignore[arg-type]
    assert (
        effects[0]["identified"] == "length change only"
        and "encoder_offset#3" in (effects[0]["ci_note"])
    )
    assert "identified" not in effects[1]
    sel.ties = {point.key: ["encoder_offset#2"]}  # another muscle's offset says nothing
    effects = [{"name": "attachment_offset", "ci": {}}, {"name": "payload_mass", "ci": {}}]
    _mark_length_only(sel, effects)  # type: ignore[arg-type]
    assert "identified" not in effects[0]


def test_one_round_past_the_searchs_floor_then_the_search_ends() -> None:
    def make() -> LinearEngine:
        # a takes the gap within the search's floor; b and c each lower what is left, but a
        # part outside the library keeps it above the verdict's floor
        eng = LinearEngine({"a": 1.5, "b": 0.4, "c": 0.3}, seed=2)
        eng.y = eng.y + np.sqrt(0.4) * np.sin(np.arange(len(eng.y)) * 0.013)
        return eng

    lib = [Candidate(k) for k in "abcde"]
    free = greedy(make(), lib, Rules(rounds_past_floor=2))
    assert free.accepted == ["a", "b", "c"] and free.verdict == "unexplained"
    sel = greedy(make(), lib)
    assert sel.accepted == ["a", "b"] and sel.verdict == "unexplained"
    assert at_floor(sel.baseline.held_chi2n, sel.trials[0].fit.held_chi2n, Rules())
    assert len(sel.screens) == 2


def test_report_md_says_where_the_verdicts_floor_came_from() -> None:
    from sim_plant.gap.report import _floor_source

    own = _floor_source({"sigma_rest_pairs": 848, "noise_floor_own": 1.052, "verdict_floor": 1.052})
    assert "error of σ from 848" in own
    capped = _floor_source({"sigma_rest_pairs": 439, "noise_floor_own": 1.14, "verdict_floor": 1.1})
    assert "would allow 1.14" in capped and "never looser" in capped
    assert "as set" in _floor_source({"sigma_rest_pairs": 848, "noise_floor_own": None,
                                      "verdict_floor": 1.4})  # fmt: skip
    assert _floor_source({"verdict_floor": 1.1}) == ""  # a report written before the field
