"""The selection layer: which candidate effect, if any, the measured data asks for.

It knows nothing about MuJoCo. An ``Engine`` fits a set of candidate effects jointly and scores the
fit on training and held-out trajectories; this module shortlists candidates, runs the greedy
accept/reject loop with joint refits, and states the verdict.
"""

from __future__ import annotations

import logging
import math
import time
from collections.abc import Callable
from dataclasses import dataclass, field, replace
from typing import Protocol

from sim_plant.gap.stats import bic

log = logging.getLogger("sim_plant.gap")


@dataclass(frozen=True, order=True)
class Candidate:
    """One effect of the registry, on one muscle for per-muscle effects, and for effects with a
    selector parameter (``joint``, ``wrap``, ``body``) on one selected part (``at``); no selector
    means the effect's default (every joint, every wrap, the last body)."""

    effect: str
    muscle: int | None = None
    selector: str | None = None
    at: int | None = None

    @property
    def key(self) -> str:
        key = self.effect if self.muscle is None else f"{self.effect}#{self.muscle}"
        return key if self.selector is None else f"{key}@{self.selector}={self.at}"

    @property
    def where(self) -> dict[str, int]:
        """The selector as effect parameters ({} for the default part)."""
        return {} if self.selector is None or self.at is None else {self.selector: self.at}


@dataclass
class FitResult:
    """A joint fit of ``candidates``: values, 95 % CI half-widths and the scores that judge it."""

    candidates: tuple[Candidate, ...]
    params: dict[str, dict[str, float]]
    ci: dict[str, dict[str, float]]
    train_chi2: float
    n_train: int
    held_chi2n: float
    at_bound: list[str] = field(default_factory=list)
    insignificant: list[str] = field(default_factory=list)

    @property
    def n_params(self) -> int:
        return sum(len(p) for p in self.params.values())

    @property
    def bic(self) -> float:
        return bic(self.train_chi2, self.n_params, self.n_train)

    @property
    def ci_finite(self) -> bool:
        return all(math.isfinite(v) for c in self.ci.values() for v in c.values())


@dataclass
class Screened:
    """A cheap prediction of what ``candidate`` added to the current model could do."""

    chi2: float  # training χ² predicted on the screening data (lower is better)
    estimate: dict[str, float] = field(default_factory=dict)  # its parameters at that χ²
    replays: int = 0  # model replays the prediction cost


class Engine(Protocol):
    """What the selection layer needs from a fitting engine."""

    def baseline(self) -> FitResult:
        """The nominal model, nothing fitted."""

    def screen_chi2(self, model: FitResult) -> float:
        """A model's χ² on the screening data (what screened χ² values are compared with)."""

    def screen(self, current: FitResult, candidate: Candidate) -> Screened:
        """A cheap prediction of the training χ² with ``candidate`` added."""

    def fit(self, candidates: tuple[Candidate, ...], warm: FitResult | None) -> FitResult:
        """Fit all ``candidates`` jointly (multi-start), score on training and held-out data."""


@dataclass(frozen=True)
class Rules:
    """When a candidate is accepted."""

    min_rel_drop: float = 0.03  # held-out χ²/N must fall by this fraction of its current value
    min_delta_bic: float = 10.0
    shortlist: int = 3  # at most this many candidates fully fitted in the first round
    shortlist_later: int = 3  # and in later rounds (each fit there refits every accepted effect)
    # after the screen's best, a candidate is fully fitted only if its screened drop of the
    # training χ² is at least this fraction of the best one's
    screen_cut: float = 0.1
    # once a fit passes at the noise floor, a further candidate is fitted only if its screened
    # χ² is within this factor of that fit's χ² on the screening data (else it cannot tie)
    screen_margin: float = 1.1
    max_effects: int = 3
    # rounds the greedy runs once the gap is within the search's floor but not the verdict's
    rounds_past_floor: int = 1
    # the search's floor: once the held-out gap is within the suite's criterion (``at_floor``)
    # the greedy stops, and a runner-up that screens worse than such a fit is not fitted
    floor_chi2n: float = 1.5
    # the suite's criterion for a closed gap (``at_floor``): where the gap starts clearly above
    # the noise it must also fall by ``closed_drop``; where it starts small, that fraction of
    # its excess over the floor 1 must be gone, or it must end within ``floor_tol`` of 1 (the
    # error of the σ estimate: the hidden effects themselves score 0.91-1.05 held out)
    clearly_above_noise: float = 5.0
    closed_drop: float = 0.8
    floor_tol: float = 1.1
    # the verdict's floor (``at_noise``): "effects" only when the corrected model's held-out
    # χ²/N is the noise itself, 1 within the error of the σ estimate from the rest frames. A
    # stand-in (a look-alike effect in place of the missing one) can pass the search's floor
    # with a residual still measurably above the noise; the verdict then says "unexplained" and
    # lists it as partial. A significance bound on χ²/N from the held-out residual's effective
    # sample count (1 + 3 sqrt(2 tau / N)) is below this for white noise over a default
    # recording: the σ error is what limits. ``gap find --floor`` loosens it for noise that is
    # not white, or a σ that the rest frames estimate poorly.
    verdict_floor: float = 1.1
    # ``find`` tightens the verdict's floor to the recording's own (``stats.noise_floor``: 1 +
    # ``floor_z`` errors of χ²/N from the σ estimate, which falls with rest frames and channels),
    # never loosens it; ``gap find --floor`` sets the floor as given
    floor_from_noise: bool = True
    floor_z: float = 3.0
    tie_rel: float = 0.01  # alternatives within this relative held-out margin are reported as ties
    # a declared look-alike screened within this fraction of one fitted in the same round is
    # fitted only where that one reached the noise (two route points of one wire over a
    # constant moment arm screen alike to 0.1 % and fit alike)
    alike_screen_rel: float = 0.005


@dataclass
class Trial:
    """One fully fitted candidate in one round, and why it was or was not taken."""

    round: int
    candidate: Candidate
    screen_chi2: float
    fit: FitResult
    reasons: list[str]
    dropped: list[str] = field(default_factory=list)  # accepted effects it replaced

    @property
    def passed(self) -> bool:
        return not self.reasons


@dataclass
class ScreenRow:
    """One candidate in one round's screen: its screened score and whether it was fitted."""

    round: int
    rank: int
    candidate: Candidate
    screened: Screened
    drop: float  # screened drop of the screening χ², as a fraction of the current one
    of_best: float  # that drop as a fraction of the round's best drop
    fitted: bool
    why: str


@dataclass
class Selection:
    verdict: str
    baseline: FitResult
    final: FitResult
    trials: list[Trial]
    screens: list[list[ScreenRow]]
    ties: dict[str, list[str]]
    accepted: list[str] = field(default_factory=list)  # key taken in each round, in order
    # per taken key: the other passing candidates of its round that also bring the held-out gap
    # to the verdict's floor (``at_noise``), beyond the ties: the verdict would take either one
    alikes: dict[str, list[str]] = field(default_factory=dict)
    # taken in a round, then dropped: the joint refits that followed left it redundant
    pruned: list[str] = field(default_factory=list)
    # (taken, put in its place): a declared look-alike refitted with the final set did better
    swapped: list[tuple[str, str]] = field(default_factory=list)
    # ("A+B", C, held-out χ²/N with A and B, with C): one effect took the place of two
    merged: list[tuple[str, str, float, float]] = field(default_factory=list)

    @property
    def partial(self) -> bool:
        """Effects were taken but the gap they leave is above the floor."""
        return self.verdict == "unexplained" and bool(self.final.candidates)


def at_floor(before: float, after: float, rules: Rules) -> bool:
    """True when a correction brings the held-out χ²/N from ``before`` to the noise floor by the
    suite's criterion (``Rules``): ≤ ``floor_chi2n``, and ``closed_drop`` of the gap (above
    ``clearly_above_noise``) or of its excess over 1 (below) gone; a gap brought within
    ``floor_tol`` of 1 is at the floor even where the start was only just above 5 (the plain
    80 % would then ask for less than the noise itself)."""
    if after > rules.floor_chi2n:
        return False
    if after <= rules.floor_tol:  # at 1 within the σ estimate's error, whatever the start
        return True
    if before >= rules.clearly_above_noise:
        return after <= (1.0 - rules.closed_drop) * before
    return before - after >= rules.closed_drop * (before - 1.0)


def at_noise(before: float, after: float, rules: Rules) -> bool:
    """True when a correction brings the held-out χ²/N to the verdict's floor: ``at_floor``
    with ``verdict_floor`` in place of the search's ``floor_chi2n`` (at the default 1.1, simply
    ≤ 1.1; a looser ``--floor`` keeps the suite's 80 % rule above ``floor_tol``)."""
    return at_floor(before, after, replace(rules, floor_chi2n=rules.verdict_floor))


def judge(current: FitResult, new: FitResult, rules: Rules) -> list[str]:
    """Reasons to reject ``new`` against ``current`` (empty: accept)."""
    reasons = []
    drop = current.held_chi2n - new.held_chi2n
    if drop < rules.min_rel_drop * current.held_chi2n:
        reasons.append(
            f"held-out chi2/N {current.held_chi2n:.3f} -> {new.held_chi2n:.3f}: not a clear drop"
        )
    d_bic = current.bic - new.bic
    if d_bic <= rules.min_delta_bic:
        reasons.append(f"delta BIC {d_bic:.1f} <= {rules.min_delta_bic}")
    if not new.ci_finite:
        reasons.append("confidence interval not finite")
    if new.at_bound:
        reasons.append(f"at a bound: {', '.join(new.at_bound)}")
    if new.insignificant:
        reasons.append(f"not distinguishable from nominal: {', '.join(new.insignificant)}")
    return reasons


def rank_screen(
    base_chi2: float, scores: dict[Candidate, Screened], rules: Rules, k: int
) -> list[ScreenRow]:
    """Order a round's screen and decide what is fully fitted: the best always, then up to the
    shortlist those whose screened drop is at least ``screen_cut`` of the best one's."""
    order = sorted(scores, key=lambda c: scores[c].chi2)
    limit = rules.shortlist if k == 0 else rules.shortlist_later
    best = base_chi2 - scores[order[0]].chi2 if order else 0.0
    rows = []
    for rank, c in enumerate(order, 1):
        drop = base_chi2 - scores[c].chi2
        of_best = drop / best if best > 0 else 0.0
        if rank == 1:
            fitted, why = True, "best screened"
        elif rank > limit:
            fitted, why = False, f"rank {rank}: only the best {limit} are fitted"
        elif of_best < rules.screen_cut:
            fitted, why = (
                False,
                f"screened drop {of_best:.1%} of the best's < {rules.screen_cut:.0%}",
            )
        else:
            fitted, why = True, f"screened drop {of_best:.0%} of the best's"
        rows.append(ScreenRow(k, rank, c, scores[c], drop / max(base_chi2, 1e-300), of_best,
                              fitted, why))  # fmt: skip
    return rows


Related = Callable[[Candidate, Candidate], bool]


def _round(
    engine: Engine,
    current: FitResult,
    library: list[Candidate],
    rules: Rules,
    k: int,
    related: Related | None = None,
) -> tuple[list[ScreenRow], list[Trial]]:
    taken = {c.key for c in current.candidates}
    pool = [c for c in library if c.key not in taken]
    rows = rank_screen(engine.screen_chi2(current), {c: engine.screen(current, c) for c in pool},
                       rules, k)  # fmt: skip
    trials: list[Trial] = []
    floor_chi2: float | None = None  # the first passing fit at the noise, on the screening data
    at_noise_fit: Candidate | None = None
    for row in (r for r in rows if r.fitted):
        # a declared look-alike of the fit at the noise is fitted whatever it screened (within
        # the shortlist): only a fit says whether this recording tells the two apart (a wire
        # over a constant moment arm changes length alike whichever end moves)
        alike = (
            at_noise_fit is not None
            and related is not None
            and related(at_noise_fit, row.candidate)
        )
        if (floor_chi2 is not None and not alike
                and row.screened.chi2 > rules.screen_margin * floor_chi2):  # fmt: skip
            row.fitted = False
            row.why = (f"screened chi2 {row.screened.chi2:.4g} > {rules.screen_margin} x "
                       f"{floor_chi2:.4g} of a passing fit at the noise floor")  # fmt: skip
            continue
        twin = _screened_twin(row, trials, related, rules) if not alike else None
        if twin is not None:
            # the screen cannot tell it from a declared look-alike fitted in this round, and
            # that one did not reach the noise (else ``alike`` above): its fit adds nothing
            row.fitted = False
            row.why = (f"screened within {rules.alike_screen_rel:.1%} of its declared "
                       f"look-alike {twin}, fitted and not at the noise")  # fmt: skip
            continue
        res = engine.fit((*current.candidates, row.candidate), warm=current)
        trial = Trial(k, row.candidate, row.screened.chi2, res, judge(current, res, rules))
        trial = _replacing(engine, current, trial, rules)
        trials.append(trial)
        # only a fit at the verdict's floor makes worse screens pointless: a stand-in between
        # the two floors (an encoder offset for a moved origin point) must not keep the truth,
        # screened just behind it, from being fitted
        if floor_chi2 is None and trial.passed and res.held_chi2n <= rules.verdict_floor:
            floor_chi2, at_noise_fit = engine.screen_chi2(res), row.candidate
    return rows, trials


def _screened_twin(
    row: ScreenRow, trials: list[Trial], related: Related | None, rules: Rules
) -> str | None:
    """The key of a candidate fitted in this round that is a declared look-alike of ``row``'s
    and screened within ``Rules.alike_screen_rel`` of it (None: there is none)."""
    if related is None:
        return None
    for t in trials:
        close = abs(row.screened.chi2 - t.screen_chi2) <= rules.alike_screen_rel * t.screen_chi2
        if close and related(t.candidate, row.candidate):
            return t.candidate.key
    return None


def _sound(res: FitResult) -> bool:
    """A refit that may stand for the model: no parameter at a bound or indistinguishable from
    nominal, and finite intervals (``judge``'s tests beyond the drop and the BIC)."""
    return not res.at_bound and not res.insignificant and res.ci_finite


def _refit_without(
    engine: Engine, current: FitResult, gone: set[str], new: Candidate | None = None
) -> FitResult:
    """The current model without the effects keyed in ``gone`` (plus ``new``), refitted from the
    values the rest had."""
    rest = tuple(c for c in current.candidates if c.key not in gone)
    params = {k: v for k, v in current.params.items() if k not in gone}
    cands = rest if new is None else (*rest, new)
    return engine.fit(cands, warm=replace(current, candidates=rest, params=params))


def _replacing(engine: Engine, current: FitResult, trial: Trial, rules: Rules) -> Trial:
    """A candidate that pushes an accepted effect to a bound of its range explains what that
    effect stood in for (joint damping taken first for a sensor delay goes to 0 once the delay
    is fitted, and the trial would be rejected "at a bound"). The candidate is refitted without
    those effects, and that fit is judged against the current model instead."""
    new = trial.candidate.key
    stuck = {label.rsplit(".", 1)[0] for label in trial.fit.at_bound}
    if trial.passed or not stuck or new in stuck:
        return trial
    res = _refit_without(engine, current, stuck, trial.candidate)
    reasons = judge(current, res, rules)
    if reasons:
        return trial
    return Trial(trial.round, trial.candidate, trial.screen_chi2, res, reasons, sorted(stuck))


def recheck_alikes(
    engine: Engine,
    base: FitResult,
    current: FitResult,
    trials: list[Trial],
    related: Related,
    rules: Rules,
) -> tuple[FitResult, dict[str, list[str]], dict[str, list[str]], list[tuple[str, str]]]:
    """Each taken effect against the declared look-alikes that passed in the rounds, refitted
    with the final set in its place: in an early round the look-alike lost to it while another
    effect was still missing (an encoder offset lost 3 % to a point moved along the wire before
    the backlash was fitted), and the comparison that counts is the one with everything else in.
    Returns the model (a look-alike better by more than the tie margin takes the place), the
    ties and at-floor look-alikes found, and the swaps."""
    ties: dict[str, list[str]] = {}
    alikes: dict[str, list[str]] = {}
    swapped: list[tuple[str, str]] = []
    for c in list(current.candidates):
        if c not in current.candidates:
            continue
        taken = {x.key for x in current.candidates}
        alts = {
            t.candidate.key: t.candidate
            for t in trials
            if t.passed and t.candidate.key not in taken and related(c, t.candidate)
        }
        for a in alts.values():
            res = _refit_without(engine, current, {c.key}, a)
            if not _sound(res) or not at_noise(base.held_chi2n, res.held_chi2n, rules):
                continue
            margin = rules.tie_rel * current.held_chi2n
            if res.held_chi2n < current.held_chi2n - margin:
                swapped.append((c.key, a.key))
                alikes.setdefault(a.key, []).append(c.key)
                current = res
                break
            kind = ties if abs(res.held_chi2n - current.held_chi2n) <= margin else alikes
            kind.setdefault(c.key, []).append(a.key)
    return current, ties, alikes, swapped


def two_for_one(
    engine: Engine,
    base: FitResult,
    current: FitResult,
    trials: list[Trial],
    related: Related,
    rules: Rules,
) -> tuple[FitResult, list[tuple[str, str, float, float]]]:
    """Two taken effects that together stand in for one: a candidate declared a look-alike of
    both (a longer link, of a payload and of a lighter link: together they put the torque and
    the inertia where the longer link does) is refitted with the rest in their place. The
    greedy adds one effect a round, so it cannot take back two stand-ins for the one that both
    imitate. Where the single one ends at the noise and held out within ``Rules.tie_rel`` of the
    pair, it takes their place: the data does not ask for the extra effect. Returns the model
    and each merge as (the pair as "A+B", the one taken for it, the pair's and its held-out
    χ²/N)."""
    merged: list[tuple[str, str, float, float]] = []
    while len(current.candidates) >= 2:
        taken = {x.key for x in current.candidates}
        alts = {t.candidate.key: t.candidate for t in trials
                if t.passed and t.candidate.key not in taken}  # fmt: skip
        pairs = [(a, b) for i, a in enumerate(current.candidates)
                 for b in current.candidates[i + 1 :]]  # fmt: skip
        best: tuple[FitResult, str, str] | None = None
        for a, b in pairs:
            for c in alts.values():
                if not (related(a, c) and related(b, c)):
                    continue
                res = _refit_without(engine, current, {a.key, b.key}, c)
                tied = res.held_chi2n <= current.held_chi2n * (1.0 + rules.tie_rel)
                good = _sound(res) and tied and at_noise(base.held_chi2n, res.held_chi2n, rules)
                if good and (best is None or res.held_chi2n < best[0].held_chi2n):
                    best = (res, f"{a.key}+{b.key}", c.key)
        if best is None:
            break
        res, pair, one = best
        merged.append((pair, one, current.held_chi2n, res.held_chi2n))
        current = res
    return current, merged


def prune(engine: Engine, current: FitResult, rules: Rules) -> tuple[FitResult, list[str]]:
    """The backward step of the greedy: an effect taken early can be left redundant by the joint
    refits that followed (arm5: an encoder offset taken before the moved attachment point that
    caused it ended at 0.135 mm, significant but useless). Drop the effect whose removal, the rest
    refitted, raises the held-out χ²/N least, while that rise stays under ``min_rel_drop`` (the
    drop a candidate must bring to be taken) and the fit passes the other tests; repeat."""
    pruned: list[str] = []
    while len(current.candidates) > 1:
        best: FitResult | None = None
        gone = ""
        for c in current.candidates:
            res = _refit_without(engine, current, {c.key})
            small = res.held_chi2n <= (1.0 + rules.min_rel_drop) * current.held_chi2n
            if _sound(res) and small and (best is None or res.held_chi2n < best.held_chi2n):
                best, gone = res, c.key
        if best is None:
            break
        current = best
        pruned.append(gone)
    return current, pruned


def greedy(
    engine: Engine,
    library: list[Candidate],
    rules: Rules | None = None,
    related: Related | None = None,
) -> Selection:
    """Add the best passing candidate, refit all accepted jointly, until none passes.
    ``related(a, b)``: b is a declared look-alike of a (fitted even where it screens worse)."""
    rules = rules or Rules()
    base = engine.baseline()
    current = base
    all_trials: list[Trial] = []
    screens: list[list[ScreenRow]] = []
    ties: dict[str, list[str]] = {}
    accepted: list[str] = []
    alikes: dict[str, list[str]] = {}
    t0 = time.monotonic()
    log.info("nominal twin: held-out chi2/N %.4g; %d candidates", base.held_chi2n, len(library))
    past_floor = 0  # rounds started with the gap within the search's floor
    for k in range(rules.max_effects):
        # on while the gap is above the verdict's floor: a stand-in between the two floors may
        # leave room for the effect it stands in for, or for the second of a pair; that takes
        # one round, and further rounds there stack stand-ins on a gap the search accepts
        if k > 0 and at_noise(base.held_chi2n, current.held_chi2n, rules):
            break
        if k > 0 and at_floor(base.held_chi2n, current.held_chi2n, rules):
            past_floor += 1
            if past_floor > rules.rounds_past_floor:
                log.info("round %d not run: %d round(s) past the search's floor gave no fit at "
                         "the noise", k + 1, rules.rounds_past_floor)  # fmt: skip
                break
        rows, trials = _round(engine, current, library, rules, k, related)
        screens.append(rows)
        all_trials.extend(trials)
        passing = [t for t in trials if t.passed]
        if not passing:
            log.info("round %d: %d screened, %d fitted, none passes (%.0f s)", k + 1, len(rows),
                     len(trials), time.monotonic() - t0)  # fmt: skip
            break
        best = min(passing, key=lambda t: t.fit.held_chi2n)
        margin = rules.tie_rel * best.fit.held_chi2n
        ties[best.candidate.key] = [
            t.candidate.key
            for t in passing
            if t is not best and t.fit.held_chi2n - best.fit.held_chi2n <= margin
        ]
        alikes[best.candidate.key] = [
            t.candidate.key
            for t in passing
            if t is not best
            and t.candidate.key not in ties[best.candidate.key]
            and at_noise(base.held_chi2n, t.fit.held_chi2n, rules)
        ]
        current = best.fit
        accepted.append(best.candidate.key)
        for gone in best.dropped:  # replaced by the one taken
            ties.pop(gone, None)
            alikes.pop(gone, None)
        log.info("round %d: %d screened, %d fitted, took %s: held-out chi2/N %.4g (%.0f s)",
                 k + 1, len(rows), len(trials), best.candidate.key, current.held_chi2n,
                 time.monotonic() - t0)  # fmt: skip
    pruned: list[str] = []
    if at_noise(base.held_chi2n, current.held_chi2n, rules):
        # the backward step makes a named set minimal; a partial correction (above the noise)
        # is reported as the search found it, and the step's refits (a multi-effect fit per
        # taken effect) are not spent on it
        current, pruned = prune(engine, current, rules)
    swapped: list[tuple[str, str]] = []
    merged: list[tuple[str, str, float, float]] = []
    if related is not None and at_noise(base.held_chi2n, current.held_chi2n, rules):
        current, more_ties, more_alikes, swapped = recheck_alikes(
            engine, base, current, all_trials, related, rules
        )
        for src, dst in ((more_ties, ties), (more_alikes, alikes)):
            for key, found in src.items():
                dst[key] = sorted(set(dst.get(key, [])) | set(found))
        for old_key, _new_key in swapped:
            ties.pop(old_key, None)
            alikes.pop(old_key, None)
        current, merged = two_for_one(engine, base, current, all_trials, related, rules)
        for pair, one, _, _ in merged:
            log.info("%s taken in the place of %s", one, pair)
            for old_key in pair.split("+"):
                ties.pop(old_key, None)
                alikes.pop(old_key, None)
    if pruned:
        log.info("backward step dropped %s: held-out chi2/N %.4g", ", ".join(pruned),
                 current.held_chi2n)  # fmt: skip
    for gone in pruned:
        ties.pop(gone, None)
        alikes.pop(gone, None)
    # "effects" only when the corrected model reaches the verdict's floor; accepted effects that
    # leave a gap above it (a stand-in the search stopped at, or no fit at its floor) are a
    # partial correction of something the library does not hold
    if current.candidates and at_noise(base.held_chi2n, current.held_chi2n, rules):
        verdict = "effects"
    elif not current.candidates and base.held_chi2n <= rules.floor_chi2n:
        # nothing passed: no stand-in to tell from the truth, and a gap within the search's floor
        # is the noise as this recording can measure it (its σ error grows as it gets shorter)
        verdict = "none"
    else:
        verdict = "unexplained"
    return Selection(
        verdict, base, current, all_trials, screens, ties, accepted, alikes, pruned, swapped,
        merged
    )  # fmt: skip
