"""The verifier core driven frame by frame against the mirror-mock plant (no bus, no MuJoCo)."""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest

from hw_gateway.backends.mirror import MirrorPlant
from hw_gateway.core import GatewayCore
from hw_gateway.safety import Arbiter
from rmae.model import RmaeModel
from schemas import load_robot
from schemas.messages import AnomalyReport, LengthCommand, Reply, ReplyCode
from services.verifier.core import TAKE, VerifierCore, step_kind


@pytest.fixture
def spec():
    return load_robot("elbow1")


def _gateway(spec):
    g = GatewayCore(spec, MirrorPlant(spec), Arbiter.for_control(spec.control, 0.5))
    g.start()
    cmd = LengthCommand(
        seq=0, answers_seq=0, t_ns=0, l_ref_mm=[5.0, 0.0, -5.0], source="controller"
    )
    g.on_command(cmd)
    g.step()
    return g, cmd


def _release(core, gw, req):
    """Hand authority back at the gateway; the core's answer to its reply (the new state, if
    the verifier still held authority)."""
    ok, holder = gw.take_authority("verifier", False)
    if ok:
        return core.on_authority_reply(req, Reply(ok=True, detail={"holder": holder}))
    refused = Reply.fail(ReplyCode.REFUSED, f"authority is held by {holder}", holder=holder)
    return core.on_authority_reply(req, refused)


def _run(spec, kind: str | None, d=(0.0, 99.0, 0.0), flagged=(2,), backup_ratio=1.0, state=None):
    gw, cmd = _gateway(spec)
    core = VerifierCore.for_spec(spec)
    if state is not None:
        core.state = state
    core.params = replace(core.params, backup_ratio=backup_ratio)
    model = RmaeModel.new(spec.name, spec.D, spec.M)
    core.model = model
    core.on_command(cmd)
    if kind is not None:
        gw.plant.inject_rupture(2, kind, offset_mm=50.0)
        gw.step()
    report = AnomalyReport(answers_seq=1, t_ns=0, d=list(d), flagged=list(flagged), threshold=30.0)
    actions = core.on_anomaly(report, 0.0)
    assert [step_kind(a) for a in actions] == ["take"]
    ok, holder = gw.take_authority("verifier", True)
    core.authority_granted(ok)
    done = []
    for _ in range(300):
        for a in core.on_frame(gw.frame()):
            if isinstance(a, LengthCommand):
                assert gw.on_command(a).applied
                continue
            done.append(a)
            if step_kind(a) == "offset":
                assert gw.set_offset(a.muscle, a.l_mm).ok
            if step_kind(a) == "release":
                done += _release(core, gw, a)
        gw.step()
        if not core.busy:
            break
    return core, done, gw


@pytest.mark.parametrize(("kind", "verdict"), [("a", "a"), ("b", "b"), (None, "c")])
def test_pull_test_classifies(spec, kind, verdict):
    core, done, gw = _run(spec, kind)
    assert core.verdicts == {2: verdict}
    kinds = [step_kind(a) for a in done]
    assert kinds[-2:] == ["release", "publish"]  # published once the release confirms it
    assert ("offset" in kinds) == (verdict == "b")
    state = done[-1]
    assert state.version == 1 and state.states[1] == verdict
    assert state.r == ([1, 0, 1] if verdict == "a" else [1, 1, 1])
    assert gw.arbiter.authority.holder == "controller"


def test_known_ruptured_muscles_are_not_tested_again(spec):
    core, _, _ = _run(spec, "a")
    report = AnomalyReport(answers_seq=1, t_ns=0, d=[0.0, 99.0, 0.0], flagged=[2], threshold=30.0)
    assert core.on_anomaly(report, 1.0) == []


def test_refused_authority_abandons(spec):
    core = VerifierCore.for_spec(spec)
    core.start([2], "manual")
    core.authority_granted(False)
    assert not core.busy and core.counts["authority_refused"] == 1
    assert np.all(np.array(core.state.r) == 1)


def test_no_fresh_data_abandons_before_authority_and_nothing_else(spec):
    core = VerifierCore.for_spec(spec)
    core.start([2], "manual", backups=[1])
    assert core.abandon("no sensor frame")
    assert not core.busy and core.queue == [] and core.counts["abandoned"] == 1
    assert core.state.version == 0 and core.verdicts == {}
    assert core.start([2], "manual") == [TAKE]  # a later verification starts as usual
    core.authority_granted(True)
    assert not core.abandon("too late: authority is held")


def test_an_alarm_that_persists_after_c_moves_to_the_next_suspect(spec):
    """#1 flagged, found working (c); the alarm comes back on #1: #2 (larger d of the rest) next."""
    core = VerifierCore.for_spec(spec)
    core.cleared[1] = 10.0  # as _conclude records a (c) at t = 10 s
    report = AnomalyReport(
        answers_seq=5, t_ns=10_020_000_000, d=[42.0, 26.0, 8.0], flagged=[1], threshold=30.0
    )
    assert [step_kind(a) for a in core.on_anomaly(report, 10.02)] == ["take"]
    assert core.queue == [2] and core.counts["escalations"] == 1


def test_an_alarm_that_persists_moves_only_to_a_muscle_near_the_threshold(spec):
    """#1 found working (c); the alarm comes back on #1 and the others are far under C: no
    muscle is pulled for it, and the report is counted."""
    core = VerifierCore.for_spec(spec)
    assert core.params.escalate_frac == 0.5
    core.cleared[1] = 10.0
    report = AnomalyReport(
        answers_seq=5, t_ns=10_020_000_000, d=[31.0, 9.0, 8.0], flagged=[1], threshold=30.0
    )
    assert core.on_anomaly(report, 10.02) == []
    assert not core.busy and core.counts["escalations_refused"] == 1
    assert core.counts["escalations"] == 0


def test_a_later_alarm_on_a_cleared_muscle_tests_it_again(spec):
    core = VerifierCore.for_spec(spec)
    core.cleared[1] = 10.0
    report = AnomalyReport(
        answers_seq=5, t_ns=20_000_000_000, d=[42.0, 26.0, 8.0], flagged=[1], threshold=30.0
    )
    core.on_anomaly(report, 20.0)
    assert core.queue == [1] and core.counts["escalations"] == 0


def test_c_verdict_records_the_muscle_as_cleared(spec):
    core, _, _ = _run(spec, None)
    assert core.verdicts == {2: "c"} and 2 in core.cleared


def test_a_working_flagged_muscle_is_followed_by_the_others_over_threshold(spec):
    """#2 cut, isolation flags the synergist #1 (both over C): #1 reads (c), then #2 reads (a)."""
    core, done, _ = _run(spec, "a", d=(30.27, 30.04, 11.72), flagged=(1,))
    assert core.verdicts == {1: "c", 2: "a"}
    state = [a for a in done if step_kind(a) == "publish"]
    assert len(state) == 1 and state[0].states == ["c", "a", "intact"] and state[0].r == [1, 0, 1]


def test_a_break_found_first_skips_the_backups(spec):
    """#2 flagged and found (a): #1, over C only because #2 drags it along, is not pulled."""
    core, _, _ = _run(spec, "a", d=(35.0, 99.0, 0.0), flagged=(2,))
    assert core.verdicts == {2: "a"}


def test_a_broken_muscle_just_under_threshold_is_a_backup_below_the_ratio(spec):
    """#2 broken, #1 dragged just over C and flagged, #2 just under (a system run of elbow1's
    (b): d = (30.5, 29.5, 4.1)): #2 is tested after #1's (c) only where the backups reach under
    C, and the alarm need not come back on its own."""
    d = (30.5, 29.5, 4.1)
    core, _, _ = _run(spec, "a", d=d, flagged=(1,))
    assert core.verdicts == {1: "c"}
    core, done, _ = _run(spec, "a", d=d, flagged=(1,), backup_ratio=0.5)
    assert core.verdicts == {1: "c", 2: "a"}
    assert [a.r for a in done if step_kind(a) == "publish"] == [[1, 0, 1]]


def test_no_break_tests_every_muscle_over_threshold(spec):
    core, _, _ = _run(spec, None, d=(31.0, 45.0, 10.0), flagged=(1,))
    assert core.verdicts == {1: "c", 2: "c"}


def test_maintenance_holds_alarms_until_the_repair_is_declared(spec):
    core = VerifierCore.for_spec(spec)
    report = AnomalyReport(answers_seq=1, t_ns=0, d=[2.8, 24.9, 31.5], flagged=[3], threshold=30.0)
    assert core.hold(True, "replacing #2")
    assert core.on_anomaly(report, 1.0) == [] and core.counts["alarms_held"] == 1
    state = core.repaired([2], 2_000_000_000)
    assert state is not None and core.hold_reason is None
    assert [step_kind(a) for a in core.on_anomaly(report, 3.0)] == ["take"]
    assert not core.hold(True, "busy"), "maintenance cannot start inside a verification"


def test_the_wind_in_wait_is_a_setting(spec, monkeypatch):
    from services.verifier.service import VerifierSettings

    monkeypatch.setenv("RMAE_VERIFIER_WIND_IN_FRAMES", "0")
    vs = VerifierSettings(robot="elbow1")
    assert vs.wind_in_frames == 0
    core = VerifierCore.for_spec(spec, wind_in_frames=vs.wind_in_frames)
    assert core.params.wind_in_frames == 0
    assert VerifierCore.for_spec(spec).params.wind_in_frames == 300
    monkeypatch.setenv("RMAE_VERIFIER_WIND_IN_FRAMES", "-5")
    with pytest.raises(ValueError):
        VerifierSettings(robot="elbow1")


@pytest.mark.parametrize(("robot", "number"), [("arm5", 9), ("elbow1", 2)])
def test_a_dead_motor_reads_a_on_the_twin(robot, number):
    """motor_off on the MuJoCo twin: the pull finds no tension rise, so the verdict is (a), as
    the paper reads a muscle whose motor or circuit failed."""
    from hw_gateway.backends.sim import SimConfig

    spec = load_robot(robot)
    gw = GatewayCore(spec, SimConfig().build(spec), Arbiter.for_control(spec.control, 0.5))
    gw.start()
    hold = LengthCommand(
        seq=0, answers_seq=0, t_ns=0, l_ref_mm=list(gw.reading.length_mm), source="controller"
    )
    for _ in range(30):
        gw.on_command(hold)
        gw.step()
    core = VerifierCore.for_spec(spec)
    core.on_command(hold)
    assert gw.sim_controls().inject_rupture(number, "motor_off").ok
    for _ in range(20):
        gw.on_command(hold)
        gw.step()
    d = [0.0] * spec.M
    report = AnomalyReport(answers_seq=1, t_ns=0, d=d, flagged=[number], threshold=30.0)
    assert [step_kind(a) for a in core.on_anomaly(report, 0.0)] == ["take"]
    core.authority_granted(gw.take_authority("verifier", True)[0])
    for _ in range(800):
        for a in core.on_frame(gw.frame()):
            if isinstance(a, LengthCommand):
                assert gw.on_command(a).applied
            elif step_kind(a) == "release":
                _release(core, gw, a)
        gw.step()
        if not core.busy:
            break
    assert core.verdicts == {number: "a"}
    assert core.state.r[spec.muscle_index(number)] == 0


def _pull_started(spec):
    """A verifier that took authority for a manual pull of #2 at a mirror gateway."""
    gw, cmd = _gateway(spec)
    core = VerifierCore.for_spec(spec)
    core.model = RmaeModel.new(spec.name, spec.D, spec.M)
    core.on_command(cmd)
    assert core.start([2], "manual") == [TAKE]
    core.authority_granted(gw.take_authority("verifier", True)[0])
    return gw, core


@pytest.mark.parametrize("break_", ["gateway_restart", "frames_lost"])
def test_a_pull_whose_frames_stop_answering_ends_without_a_verdict(spec, break_):
    """A router or gateway restart in the middle of a pull: the frames after it do not answer
    the pull's commands, and reading them would give an intact muscle a false (a)."""
    gw, core = _pull_started(spec)
    for _ in range(5):  # the pull is under way
        for a in core.on_frame(gw.frame()):
            assert isinstance(a, LengthCommand) and gw.on_command(a).applied
        gw.step()
    if break_ == "gateway_restart":
        gw, _ = _gateway(spec)  # a new run: its own epoch, its count from 0
        gw.epoch_ns += 1  # two starts within one clock tick still differ
    else:
        for _ in range(30):  # frames the verifier never saw
            gw.frame()
            gw.step()
    out = core.on_frame(gw.frame())
    assert [step_kind(a) for a in out] == ["release"]
    assert not core.busy and core.counts["interrupted"] == 1 and core.verdicts == {}
    assert core.state.version == 0 and core.state.r == [1, 1, 1]
    assert core.events[-1]["event"] == "verification_interrupted"
    # the next alarm starts a verification from scratch, which concludes as usual
    gw.take_authority("verifier", False)
    assert core.start([2], "manual") == [TAKE]
    core.authority_granted(gw.take_authority("verifier", True)[0])
    for _ in range(300):
        for a in core.on_frame(gw.frame()):
            if isinstance(a, LengthCommand):
                assert gw.on_command(a).applied
            elif step_kind(a) == "release":
                assert [step_kind(b) for b in _release(core, gw, a)] == ["publish"]
        gw.step()
        if not core.busy:
            break
    assert core.verdicts == {2: "c"} and core.state.version == 1


def test_a_verdict_is_not_published_when_authority_was_lost_during_the_pull(spec):
    """The router restarted mid-pull: the gateway saw the verifier leave and gave authority
    back to the controller, so the pull's commands were refused and an intact muscle read as
    if it did not answer. The release is refused, and the verdict with it."""
    gw, core = _pull_started(spec)
    assert gw.holder_left("verifier")  # its liveliness token vanished with the router
    out = []
    for _ in range(800):
        for a in core.on_frame(gw.frame()):
            if isinstance(a, LengthCommand):
                assert not gw.on_command(a).applied  # refused: not the authority
            elif step_kind(a) == "release":
                out += _release(core, gw, a)
        gw.step()
        if not core.busy:
            break
    assert [step_kind(a) for a in out] == ["release"]  # released again, nothing published
    assert core.counts["interrupted"] == 1 and core.verdicts == {}
    assert core.state.version == 0 and core.state.r == [1, 1, 1]
    assert "authority lost" in core.events[-1]["detail"]["why"]


def test_every_muscle_reading_ruptured_publishes_no_state_and_holds_for_maintenance(spec):
    """No service can take r = 0 everywhere (RMAE has no muscle left): the verifier does not
    publish it, hands authority back and holds alarms until maintenance ends."""
    from schemas.messages import RuptureState

    before = RuptureState(version=4, t_ns=0, r=[0, 1, 0], states=["a", "intact", "a"],
                          offsets_mm=[0.0] * 3)  # fmt: skip
    core, done, gw = _run(spec, "a", state=before)
    kinds = [step_kind(a) for a in done]
    assert "publish" not in kinds and kinds[-1] == "release"
    assert core.state == before and not core.busy
    assert core.counts["all_ruptured_refused"] == 1
    assert core.hold_reason is not None and "every muscle reads ruptured" in core.hold_reason
    assert gw.arbiter.authority.holder == "controller"
    report = AnomalyReport(answers_seq=9, t_ns=0, d=[0.0, 99.0, 0.0], flagged=[2], threshold=30.0)
    assert core.on_anomaly(report, 5.0) == [] and core.counts["alarms_held"] == 1
    with pytest.raises(ValueError, match="every muscle is marked ruptured"):
        RuptureState(version=5, t_ns=0, r=[0, 0, 0], states=["a"] * 3, offsets_mm=[0.0] * 3)


def _twin_gateway(spec):
    from hw_gateway.backends.sim import SimConfig

    gw = GatewayCore(spec, SimConfig().build(spec), Arbiter.for_control(spec.control, 0.5))
    gw.start()
    return gw


def _verify_on_twin(core, gw, number, frames=1500):
    report = AnomalyReport(answers_seq=1, t_ns=0, d=[0.0] * gw.spec.M, flagged=[number],
                           threshold=30.0)  # fmt: skip
    assert [step_kind(a) for a in core.on_anomaly(report, 0.0)] == ["take"]
    core.authority_granted(gw.take_authority("verifier", True)[0])
    published = []
    for _ in range(frames):
        for a in core.on_frame(gw.frame()):
            if isinstance(a, LengthCommand):
                assert gw.on_command(a).applied
            elif step_kind(a) == "release":
                published += _release(core, gw, a)
        gw.step()
        if not core.busy:
            break
    return published


@pytest.mark.parametrize(("direction", "cut"), [("out", False), ("out", True), ("in", False)])
def test_a_wire_commanded_far_from_its_route_is_held_taut_for_the_pull(spec, direction, cut):
    """A hostile controller's commands: every wire paid out to the motors' stop (~80 mm slack on
    the twin: a pull of 10 mm read (a), and judged against the command a taut wire read (b)),
    or every wire wound in to the gateway's tension clip (no rise possible: (a)). The verifier
    holds such a muscle at its taut length and pulls from there: (c). A cut wire still reads
    (a)."""
    gw = _twin_gateway(spec)
    if cut:
        assert gw.sim_controls().inject_rupture(2, "a").ok
    l_ref = np.asarray(gw.reading.length_mm, dtype=float)
    for seq in range(1, 121):
        fr = gw.frame()
        if direction == "out":  # 4 mm per frame (the rate limit) up to the range's top
            l_ref = np.minimum(l_ref + 4.0, 200.0)
        else:  # 400 mm in from the reading: the gateway clips to its tension limit
            l_ref = np.asarray(fr.length_mm) - 400.0
        last = LengthCommand(seq=seq, answers_seq=fr.seq, t_ns=0, l_ref_mm=l_ref.tolist(),
                             source="controller")  # fmt: skip
        gw.on_command(last)
        gw.step()
    reading = gw.frame()
    if direction == "out":
        assert max(reading.tension_n) < 1.0 and min(reading.length_mm) > 60.0  # all slack
    else:
        assert min(reading.tension_n) > 0.5 * spec.control.tension_max_n  # all at the clip
    core = VerifierCore.for_spec(spec)
    core.on_command(last)
    published = _verify_on_twin(core, gw, 2 if cut else 1)
    assert core.verdicts == ({2: "a"} if cut else {1: "c"})
    assert core.counts["far_commands_held"] == 3
    assert len(published) == 1 and published[0].r == ([1, 0, 1] if cut else [1, 1, 1])


def test_a_wire_that_carries_load_from_the_start_of_the_pull_is_on():
    """At the gateway's tension clip a working wire cannot rise: no rise is not (a) then."""
    from rmae.params import VerifyParams
    from rmae.verifier import PullTest, Verdict

    p = VerifyParams.from_control(load_robot("elbow1").control, wind_in_frames=0)
    assert p.loaded_n == 150.0
    for f0, verdict in ((260.0, Verdict.FALSE_ALARM), (0.5, Verdict.RUPTURED)):
        t = PullTest(0, 10.0, p)
        step = t.step([f0, 20.0, 20.0], [10.0, 0.0, 0.0])
        while step.verdict is None:
            step = t.step([f0, 20.0, 20.0], [10.0, 0.0, 0.0])
        assert step.verdict is verdict and t.frames == p.settle_frames
