"""Rupture verification: the pull test state machine and the length-offset re-initialisation.

``PullTest`` is driven one sensor frame at a time (``step``), so an in-process experiment and a bus
service drive it the same way; ``run_pull_test`` drives it against any ``PlantLike``.
Pull test for muscle i: first wait, holding every command, until l_i has stopped moving
(``VerifyParams.wind_in_*``; beyond the paper: a wire whose end came off is slack while its motor
winds it in, and a pull then shows no tension), then command l_ref,i = l_cur,i − Δl_pull (never
below the l_ref it had before the test minus Δl_max: the winding safety limit). If f_i rises by
more than Δf_thre within ``settle_frames`` the muscle works: (b) when |l_cur,i − l_ref,i| >
Δl_thre, l_ref,i being the command the muscle had before the test (the wire end fell off and the
motor wound it in), else (c).
No rise: (a), ruptured, unless f_i carried ``loaded_n`` at the start (beyond the paper: a wire
at the gateway's tension clip cannot rise, and carries load, so it is on: (b)/(c) as above).
``reinit_length`` runs the z-update loop on
L_verify = w8‖θ − θ_cur‖ + w9‖f − f_cur‖ + w10‖r_offset⊗(l − l_cur)‖ from z = h_enc,i(θ_cur, f_cur)
and returns l_est = h_dec,l(z).
"""

from __future__ import annotations

from collections import deque
from dataclasses import dataclass
from enum import StrEnum
from typing import Protocol

import numpy as np

from rmae import units, validate
from rmae.errors import RmaeInputError
from rmae.infer import net_inputs
from rmae.model import RmaeModel
from rmae.params import VerifyParams
from rmae.zsearch import NormTerm, search

_VERIFYPARAMS = VerifyParams()


class Verdict(StrEnum):
    RUPTURED = "a"
    OFFSET = "b"
    FALSE_ALARM = "c"


@dataclass
class VerifyStep:
    l_ref_mm: float | None  # the command to send for the muscle this frame (None: none)
    verdict: Verdict | None  # set on the frame the test ends
    df_n: float  # tension rise so far
    dl_mm: float  # l_cur,i − l_ref,i(before the test)


class PullTest:
    """Non-blocking pull test of one muscle (index ``i``, 0-based)."""

    def __init__(
        self,
        i: int,
        l_ref_before_mm: float,
        params: VerifyParams = _VERIFYPARAMS,
        taut_mm: float | None = None,
    ) -> None:
        self.i = validate.count("i", i, minimum=0)
        self.l_ref_before_mm = float(validate.vector("l_ref_before_mm", [l_ref_before_mm], 1)[0])
        # the muscle's taut length where the command before the test is no reference (far from
        # its route, services.verifier): the pull winds up to Δl_max past it (or past the
        # reading, if shorter), which takes up any slack, and a rise reads (c): there is no
        # command to measure an offset against
        self.taut_mm = (
            None if taut_mm is None else float(validate.vector("taut_mm", [taut_mm], 1)[0])
        )
        self.params = params
        self.frames = 0
        self.f0_n: float | None = None
        self.l_pull_mm: float | None = None
        self.verdict: Verdict | None = None
        self.wait_frames = 0  # frames held before the pull while l_i was still moving
        self._recent: deque[float] = deque(maxlen=params.wind_in_window)

    @property
    def done(self) -> bool:
        return self.verdict is not None

    def step(self, f_n: object, l_mm: object) -> VerifyStep:
        """Feed one frame (f [N], l [mm], all muscles); returns the command and any verdict."""
        f = np.asarray(f_n, dtype=np.float64)
        l = np.asarray(l_mm, dtype=np.float64)
        if f.ndim != 1 or f.shape != l.shape or self.i >= f.shape[0]:
            raise RmaeInputError(f"step: f_n and l_mm must be equal (M,) vectors, muscle {self.i}")
        if not (np.isfinite(f[self.i]) and np.isfinite(l[self.i])):
            raise RmaeInputError(f"step: non-finite reading for muscle index {self.i}")
        fi, li = float(f[self.i]), float(l[self.i])
        p = self.params
        dl = li - self.l_ref_before_mm
        if self.done:
            return VerifyStep(None, self.verdict, 0.0, dl)
        if self.f0_n is None:
            if self._winding(li):
                return VerifyStep(None, None, 0.0, dl)
            self.f0_n = fi
            if self.taut_mm is None:
                self.l_pull_mm = max(li - p.dl_pull_mm, self.l_ref_before_mm - p.dl_max_mm)
            else:
                self.l_pull_mm = min(li, self.taut_mm) - p.dl_max_mm
            return VerifyStep(self.l_pull_mm, None, 0.0, dl)
        self.frames += 1
        df = fi - self.f0_n
        if df > p.df_thre_n or (self.f0_n >= p.loaded_n and self.frames >= p.settle_frames):
            # a rise, or a wire that carried ``loaded_n`` from the start: the muscle works
            offset = self.taut_mm is None and abs(dl) > p.dl_thre_mm
            self.verdict = Verdict.OFFSET if offset else Verdict.FALSE_ALARM
        elif self.frames >= p.settle_frames:
            self.verdict = Verdict.RUPTURED
        return VerifyStep(self.l_pull_mm, self.verdict, df, dl)

    def _winding(self, li: float) -> bool:
        """True while l_i still moves (its motor winding in a slack wire) and the wait may last."""
        p = self.params
        if p.wind_in_frames == 0:
            return False
        self._recent.append(li)
        full = len(self._recent) == self._recent.maxlen
        if full and max(self._recent) - min(self._recent) < p.wind_in_still_mm:
            return False
        if full and self.wait_frames >= p.wind_in_frames:
            return False  # it never settled: pull anyway
        if full:
            self.wait_frames += 1
        return True


def verification_order(
    d: object,
    flagged: list[int],
    r: object,
    c_thre: float,
    cleared: set[int] | frozenset[int],
    backup_ratio: float = 1.0,
    escalate_frac: float = 0.0,
) -> tuple[list[int], list[int]]:
    """Which muscles (0-based) an alarm sends to the pull test: (to test, backups).

    The flagged muscles come first. The other intact muscles over ``backup_ratio · c_thre`` are
    backups, most anomalous first, to be tested only until one reads (a) or (b): with few
    muscles one broken muscle drags its synergists' reconstruction up with its own, and the
    working synergist may cross the threshold first (elbow1, #2's end off: d = (30.5, 29.5,
    4.1), #1 flagged, and the alarm need not come back once #1 reads (c)). Muscles in
    ``cleared`` (just found working) are not tested again; if every flagged muscle is cleared,
    the most anomalous other intact muscle is tested instead, since the alarm that persists is
    not theirs, if its d_j is over ``escalate_frac · c_thre`` (none else: nothing to test).
    """
    if not 0.0 < backup_ratio <= 1.0:
        raise RmaeInputError(f"backup_ratio must be in (0, 1], got {backup_ratio}")
    dd = np.asarray(d, dtype=np.float64)
    rr = validate.rupture(r, dd.shape[0])
    ranked = [int(j) for j in np.argsort(-dd, kind="stable") if rr[j] > 0 and int(j) not in cleared]
    todo = [j for j in flagged if rr[j] > 0 and j not in cleared]
    if not todo:
        flagged_intact = [j for j in flagged if rr[j] > 0]
        near = [j for j in ranked[:1] if dd[j] > escalate_frac * c_thre]
        return (near if flagged_intact else []), []
    return todo, [j for j in ranked if dd[j] > backup_ratio * c_thre and j not in todo]


class PlantLike(Protocol):
    """What the pull test needs from a plant: frames in, one muscle's l_ref out, one period on."""

    def read_sensors(self) -> tuple[np.ndarray, np.ndarray]:
        """(f [N] (M,), l [mm] (M,)) of the latest frame."""
        ...

    def send_length(self, i: int, l_ref_mm: float) -> None:
        """Command l_ref [mm] for muscle index i (the others keep their command)."""
        ...

    def wait_period(self) -> None:
        """Advance (or wait) one control period."""
        ...


def run_pull_test(
    plant: PlantLike, i: int, l_ref_before_mm: float, params: VerifyParams = _VERIFYPARAMS
) -> tuple[Verdict, list[VerifyStep]]:
    """Blocking driver: steps a PullTest until it has a verdict (bounded by max_test_frames)."""
    test = PullTest(i, l_ref_before_mm, params)
    log: list[VerifyStep] = []
    for _ in range(params.max_test_frames):
        f, l = plant.read_sensors()
        st = test.step(f, l)
        log.append(st)
        if st.verdict is not None:
            return st.verdict, log
        if st.l_ref_mm is not None:
            plant.send_length(i, st.l_ref_mm)
        plant.wait_period()
    raise RuntimeError("pull test did not finish within max_test_frames")  # unreachable by design


def reinit_length(
    model: RmaeModel,
    i: int,
    theta_cur_rad: object,
    f_cur_n: object,
    l_cur_mm: object,
    params: VerifyParams = _VERIFYPARAMS,
) -> np.ndarray:
    """l_est [mm] (M,) from L_verify; re-initialise muscle i's length origin to l_est[i]."""
    M, D = model.M, model.D
    validate.count("i", i, minimum=0)
    if i >= M:
        raise RmaeInputError(f"i: muscle index {i} out of range for M={M}")
    th, f, _ = net_inputs(model, "i", theta_cur_rad, f_cur_n, None)
    l = units.l_to_net(validate.vector("l_cur_mm", l_cur_mm, M))[None, :]
    r_off = np.ones(M, dtype=np.float32)
    r_off[i] = 0.0
    net = model.net
    terms = [
        NormTerm(0, D, params.w8, target=th),
        NormTerm(D, D + M, params.w9, target=f),
        NormTerm(D + M, D + 2 * M, params.w10, target=l, mask=r_off),
    ]
    res = search(net, net.encode_parts("i", th, f), terms, params.search)
    return units.l_from_net(res.out[0, D + M :])
