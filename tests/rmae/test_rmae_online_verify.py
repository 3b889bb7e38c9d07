"""Online learning (sample rule, rows, r handling, it learns) and the pull-test state machine."""

from __future__ import annotations

import numpy as np
import pytest

from rmae import (
    OnlineLearner,
    OnlineParams,
    PullTest,
    RmaeInputError,
    RmaeModel,
    Verdict,
    VerifyParams,
    estimate_plain,
    run_pull_test,
)
from tests.rmae import rmae_standin as standin


def _shifted_lengths(theta: np.ndarray, f: np.ndarray) -> np.ndarray:
    """The 'real robot': routes differ from the model by a few mm (what online learning fixes)."""
    return standin.lengths_mm(theta, f) + np.array([4.0, -3.0, 2.0]) * (1.0 + 0.5 * theta)


def test_sample_rule_needs_rest_and_distance(fresh: RmaeModel) -> None:
    lrn = OnlineLearner(fresh, OnlineParams(still_frames=5))
    th, f = np.array([0.3]), np.array([40.0, 40.0, 40.0])
    l = standin.lengths_mm(th, f)
    assert not any(lrn.observe(th, f, l).taken for _ in range(4))  # not yet 5 still frames
    assert lrn.observe(th, f, l).taken
    assert not any(lrn.observe(th, f, l).taken for _ in range(10))  # same place: too close
    moving = [lrn.observe(th + 0.01 * k, f, l + k) for k in range(10)]
    assert not any(r.taken for r in moving)  # moving: not stationary
    far = th + 0.2
    results = [lrn.observe(far, f, standin.lengths_mm(far, f)) for _ in range(6)]
    assert sum(r.taken for r in results) == 1 and lrn.n_samples == 2
    lrn.reset()
    assert lrn.n_samples == 0


def test_select_picks_once_and_commit_stores(fresh: RmaeModel) -> None:
    lrn = OnlineLearner(fresh, OnlineParams(still_frames=5))
    th, f = np.array([0.3]), np.array([40.0, 40.0, 40.0])
    l = standin.lengths_mm(th, f)
    rows = [lrn.select(th, f, l) for _ in range(12)]
    picked = [r for r in rows if r is not None]
    # one candidate per still posture, even while it waits: later frames are too close to it
    assert len(picked) == 1 and lrn.n_samples == 0
    assert lrn.commit(picked[0]).taken and lrn.n_samples == 1
    lrn.pause()
    assert not lrn.commit(picked[0]).taken and lrn.n_samples == 1


def test_update_rows_and_rupture_substitution(fresh: RmaeModel, rng: np.random.Generator) -> None:
    lrn = OnlineLearner(fresh, r=[1, 0, 1])
    theta, f, l = standin.sample(11, rng)
    results = [lrn.add_sample(theta[i], f[i], l[i]) for i in range(11)]
    assert [r.updated for r in results] == [False] * 10 + [True]  # starts above N_thre = 10
    assert fresh.version == 1
    rows = lrn.batch_rows()
    assert rows.shape == (12, 7)  # N_data random + latest + zero; ×3 masks inside update
    assert np.all(rows[:, 2] == 0.0)  # f of ruptured #2 set to 0
    assert np.all(rows[-1, [0, 1, 3, 4, 6]] == 0.0)  # the zero sample, bar the substituted l_2
    assert not np.allclose(rows[:-1, 5], l[lrn.rng.integers(0, 1, 1), 1] / 100.0)


def test_extend_store_carries_samples_without_an_update(
    fresh: RmaeModel, rng: np.random.Generator
) -> None:
    first = OnlineLearner(fresh.copy())
    theta, f, l = standin.sample(12, rng)
    for i in range(12):
        first.add_sample(theta[i], f[i], l[i])
    carried = OnlineLearner(fresh)
    assert carried.extend_store(*first.samples()) == 12
    assert fresh.version == 0  # carrying is not learning
    for a, b in zip(carried.samples(), first.samples(), strict=True):
        np.testing.assert_allclose(a, b, atol=1e-6)
    assert carried.add_sample(theta[0], f[0], l[0]).updated  # above N_thre at once
    with pytest.raises(RmaeInputError, match="shape"):
        carried.extend_store(theta[:, 0], f, l)
    with pytest.raises(RmaeInputError, match="length"):
        carried.extend_store(theta[:3], f, l)
    assert carried.n_samples == 13


def test_online_learning_lowers_estimation_error(
    fresh: RmaeModel, rng: np.random.Generator
) -> None:
    theta_eval = rng.uniform(-0.4, 1.4, (100, 1))
    f_eval = rng.uniform(10.0, 120.0, (100, 3))
    l_eval = _shifted_lengths(theta_eval, f_eval)

    def rmse() -> float:
        return float(np.sqrt(np.mean((estimate_plain(fresh, f_eval, l_eval) - theta_eval) ** 2)))

    before = rmse()
    lrn = OnlineLearner(fresh, seed=3)
    theta = rng.uniform(-0.4, 1.4, (150, 1))
    f = rng.uniform(10.0, 120.0, (150, 3))
    for i in range(150):
        lrn.add_sample(theta[i], f[i], _shifted_lengths(theta[i], f[i]))
    assert rmse() < 0.6 * before, (before, rmse())


class _Muscle:
    """One muscle under stiffness control: tension builds once the wire is taut."""

    def __init__(self, works: bool, l_mm: float, slack_to_mm: float) -> None:
        self.works, self.l_mm, self.l_ref_mm, self.slack_to_mm = works, l_mm, l_mm, slack_to_mm

    def read_sensors(self) -> tuple[np.ndarray, np.ndarray]:
        if self.works:  # the wire is taut below slack_to_mm: pulling shortens little, tension rises
            f = 10.0 + max(0.0, 4.0 * (self.slack_to_mm - self.l_ref_mm))
            self.l_mm = min(self.l_mm, self.slack_to_mm)
        else:
            f = 0.3
        return np.array([20.0, f, 20.0]), np.array([0.0, self.l_mm, 0.0])

    def send_length(self, i: int, l_ref_mm: float) -> None:
        assert i == 1
        self.l_ref_mm = l_ref_mm

    def wait_period(self) -> None:
        pass


@pytest.mark.parametrize(
    ("works", "l_now", "expected"),
    [
        (False, -100.0, Verdict.RUPTURED),
        (True, -57.0, Verdict.OFFSET),
        (True, -2.0, Verdict.FALSE_ALARM),
    ],
)
def test_pull_test_classifies(works: bool, l_now: float, expected: Verdict) -> None:
    plant = _Muscle(works, l_now, slack_to_mm=l_now)
    p = VerifyParams()
    verdict, log = run_pull_test(plant, 1, l_ref_before_mm=0.0, params=p)
    assert verdict is expected
    # a still muscle is pulled as soon as the wind-in window has seen it still
    held = p.wind_in_window - 1
    assert all(st.l_ref_mm is None for st in log[:held])
    assert log[held].l_ref_mm == pytest.approx(max(l_now - 10.0, -100.0))
    if expected is Verdict.RUPTURED:
        assert len(log) == held + p.settle_frames + 1


class _Winding(_Muscle):
    """A wire end came off: the motor winds the slack in at ``speed`` mm per frame under f_bias
    (no tension on the loadcell) until the wire is taut at ``slack_to_mm``."""

    def __init__(self, slack_to_mm: float, speed_mm: float) -> None:
        super().__init__(True, 0.0, slack_to_mm)
        self.speed_mm = speed_mm

    def read_sensors(self) -> tuple[np.ndarray, np.ndarray]:
        if self.l_mm > self.slack_to_mm:  # still slack: the loadcell reads nothing
            return np.array([20.0, 0.2, 20.0]), np.array([0.0, self.l_mm, 0.0])
        return super().read_sensors()

    def wait_period(self) -> None:
        self.l_mm = max(self.slack_to_mm, self.l_mm - self.speed_mm)


def test_a_wire_still_winding_in_is_pulled_once_taut() -> None:
    # 57 mm at 0.3 mm per frame: about 2 s, as elbow1's 3 N bias winds it
    verdict, log = run_pull_test(_Winding(-57.0, 0.3), 1, 0.0, VerifyParams())
    assert verdict is Verdict.OFFSET
    first_pull = next(k for k, st in enumerate(log) if st.l_ref_mm is not None)
    assert first_pull >= 57.0 / 0.3 and log[first_pull].dl_mm == pytest.approx(-57.0)


def test_pulling_at_once_calls_the_winding_wire_ruptured() -> None:
    # the paper's order (no wait): the pull comes while the wire is slack and finds no tension
    verdict, _ = run_pull_test(_Winding(-57.0, 0.3), 1, 0.0, VerifyParams(wind_in_frames=0))
    assert verdict is Verdict.RUPTURED


def test_a_length_that_never_settles_is_pulled_after_the_wait() -> None:
    p = VerifyParams(wind_in_frames=50)
    plant = _Winding(-1000.0, 1.0)  # winds on and on
    verdict, log = run_pull_test(plant, 1, 0.0, p)
    first_pull = next(k for k, st in enumerate(log) if st.l_ref_mm is not None)
    assert first_pull == p.wind_in_window - 1 + p.wind_in_frames
    assert verdict is Verdict.RUPTURED and len(log) <= p.max_test_frames


@pytest.mark.parametrize(
    "bad",
    [
        {"wind_in_frames": -1},
        {"wind_in_window": 1},
        {"wind_in_still_mm": 0.0},
        {"settle_frames": -2},
    ],
)
def test_bad_wind_in_settings_are_refused(bad: dict) -> None:
    with pytest.raises(ValueError):
        VerifyParams(**bad)


def test_pull_test_is_non_blocking_and_checks_input() -> None:
    test = PullTest(1, 0.0, VerifyParams(wind_in_frames=0))  # the paper's order: pull at once
    step = test.step([20.0, 15.0, 20.0], [0.0, -1.0, 0.0])
    assert step.l_ref_mm == pytest.approx(-11.0) and step.verdict is None
    step = test.step([20.0, 40.0, 20.0], [0.0, -9.0, 0.0])
    assert step.verdict is Verdict.FALSE_ALARM and test.done
    with pytest.raises(ValueError):
        PullTest(1, 0.0).step([1.0, np.nan, 1.0], [0.0, 0.0, 0.0])


def test_verification_order_flagged_first_then_the_others_over_threshold():
    from rmae.verifier import verification_order

    # #2 cut, isolation flags the synergist #1: #1 first, #2 (also over C) as a backup
    assert verification_order([30.27, 30.04, 11.7], [0], [1, 1, 1], 30.0, set()) == ([0], [1])
    # a ruptured muscle is never tested again, nor a backup under C
    assert verification_order([99.0, 50.0, 40.0], [0], [1, 0, 1], 30.0, set()) == ([0], [2])
    # backups from a fraction of C: #2 just under C joins, #3 far under does not
    d = [30.5, 29.5, 4.1]
    assert verification_order(d, [0], [1, 1, 1], 30.0, set()) == ([0], [])
    assert verification_order(d, [0], [1, 1, 1], 30.0, set(), backup_ratio=0.5) == ([0], [1])
    with pytest.raises(RmaeInputError, match="backup_ratio"):
        verification_order(d, [0], [1, 1, 1], 30.0, set(), backup_ratio=0.0)
    assert verification_order([99.0, 20.0, 10.0], [0], [1, 1, 1], 30.0, set()) == ([0], [])


def test_verification_order_moves_on_from_muscles_just_found_working():
    from rmae.verifier import verification_order

    # the alarm on #1 persists right after #1 read (c): the most anomalous other muscle, #2
    assert verification_order([42.0, 26.0, 8.0], [0], [1, 1, 1], 30.0, {0}) == ([1], [])
    # nothing flagged that is intact: nothing to test
    assert verification_order([42.0, 26.0, 8.0], [1], [1, 0, 1], 30.0, set()) == ([], [])
    # a borderline alarm on arm5's #2 that persisted after #2, #3 and #5 read (c): the next
    # most anomalous, #6 at d 8.8, is far under C and is not pulled for it (it read a false (b))
    d = [1.1, 32.0, 25.5, 6.5, 9.3, 8.8, 5.6, 1.2, 4.0, 0.5]
    r = [1] * 10
    assert verification_order(d, [1], r, 30.0, {1, 2, 4}) == ([5], [])  # as before: #6
    assert verification_order(d, [1], r, 30.0, {1, 2, 4}, escalate_frac=0.5) == ([], [])
    assert verification_order(d, [1], r, 30.0, {1}, escalate_frac=0.5) == ([2], [])  # #3: 25.5
