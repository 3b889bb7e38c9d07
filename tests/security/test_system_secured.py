"""The whole system under ``rmae up``'s launcher on the secured bus (sim, lock-step, elbow1).

One run: every service joins with its own identity; a SIGKILLed learner and verifier come back
by their restart policy and report the model and rupture-state versions they had (the learner
takes the model-store's model, it does not train again); an intruder gets nowhere: no
credentials, no connection; the read-only identity's commands and the controller's rupture
state are dropped by the router, while the same command from the controller identity acts.
"""

from __future__ import annotations

import io
import os
import signal
import time
from collections.abc import Iterator

import pytest
import zenoh

from bus import request
from bus.zconfig import build_config
from experiments.harness.driver import SERVICES
from launcher.core import Launcher
from schemas import keys
from schemas.codec import decode, encode, encoding_for
from schemas.messages import LengthCommand, RuptureState, SensorFrame, Status
from tests.system.conftest import FAST_ENV, seed_store

pytestmark = pytest.mark.slow
ROBOT = "elbow1"


@pytest.fixture(scope="module")
def system(tmp_path_factory: pytest.TempPathFactory, elbow1_update) -> Iterator[Launcher]:
    tmp = tmp_path_factory.mktemp("secured")
    seed_store(tmp / "state", elbow1_update)
    log = io.StringIO()
    up = Launcher(
        profile="sim",
        lockstep=True,
        robot=ROBOT,
        env=FAST_ENV,
        state_dir=tmp / "state",
        credentials_dir=tmp / "credentials",
        secure=True,
        log=log,
        color=False,
    )
    up.log_text = log.getvalue  # type: ignore[attr-defined]
    with up:
        missing = up.wait_alive(list(SERVICES), robot=ROBOT, timeout_s=90.0)
        assert not missing, f"not alive: {missing}\n{log.getvalue()[-4000:]}"
        yield up


def _status(up: Launcher, name: str, timeout_s: float = 30.0) -> Status:
    end = time.monotonic() + timeout_s
    with up.session() as s:
        while True:
            try:
                return request(s, keys.status(ROBOT, name), None, Status, timeout_s=1.0)
            except Exception:
                if time.monotonic() > end:
                    raise
                time.sleep(0.2)


def _until(predicate, timeout_s: float, what: str):
    end = time.monotonic() + timeout_s
    while time.monotonic() < end:
        value = predicate()
        if value:
            return value
        time.sleep(0.2)
    raise AssertionError(f"timed out waiting for {what}")


def test_killed_services_come_back_with_their_versions(system: Launcher) -> None:
    up = system
    model_v = _until(lambda: _status(up, "controller").model_version, 60, "a model")
    before = {n: _status(up, n) for n in ("learner", "verifier", "controller")}
    rupture_v = before["verifier"].rupture_version
    assert before["learner"].model_version == model_v
    for name in ("learner", "verifier"):
        t0 = time.monotonic()
        os.killpg(up.pid(name), signal.SIGKILL)
        _until(lambda n=name: up.states()[n].restarts == 1, 15, f"{name} restarted")
        after = _until(
            lambda n=name: (st := _status(up, n)).model_version is not None and st, 60, name
        )
        took = time.monotonic() - t0
        assert up.states()[name].last_exit == -signal.SIGKILL
        if name == "learner":
            assert after.model_version == model_v, f"learner came back with v{after.model_version}"
        else:
            assert after.rupture_version == rupture_v
        print(f"{name}: back on the bus {took:.1f} s after SIGKILL")
    text = up.log_text()  # type: ignore[attr-defined]
    assert "service learner exited with code -9" in text and "restarted learner" in text
    assert text.count(f"model v{model_v} from the model-store") == 2, "the learner trained again"
    assert _status(up, "controller").model_version == model_v  # nobody saw a new model
    assert not up.failed.is_set()


def test_an_intruder_gets_nowhere(system: Launcher) -> None:
    up = system
    # no credentials: no connection at all
    with pytest.raises(zenoh.ZError, match="Unable to connect"):
        zenoh.open(build_config(connect=[up.endpoint], overrides={"connect/timeout_ms": 1500}))
    up.kill("controller")  # deliberately (no restart): only the test's commands may act now
    try:
        frames: list[SensorFrame] = []
        key = keys.sensors(ROBOT)
        with (
            up.session() as ro,
            up.session("controller") as ctl,
            ro.declare_subscriber(
                key, lambda s: frames.append(decode(s.payload.to_bytes(), SensorFrame, key=key))
            ),
        ):
            _until(lambda: frames, 15, "sensor frames")

            def applied() -> int:
                return int(_status(up, "gateway").detail["applied"])

            def put(session: zenoh.Session, msg: LengthCommand | RuptureState) -> None:
                # tagged as the bus tags it: only the router can make it not arrive
                key = keys.command(ROBOT) if isinstance(msg, LengthCommand) else keys.rupture(ROBOT)
                session.put(key, encode(msg), encoding=zenoh.Encoding(encoding_for(type(msg))))

            def command(seq: int) -> LengthCommand:
                f = frames[-1]
                return (
                    LengthCommand(
                        seq=seq, answers_seq=f.seq, t_ns=f.t_ns, l_ref_mm=list(f.length_mm),
                        source="controller",
                    )
                )  # fmt: skip

            start = applied()
            for i in range(20):  # the read-only identity commands: the router drops them
                put(ro, command(10_000 + i))
                time.sleep(0.02)
            rupture_v = _status(up, "verifier").rupture_version or 0
            fake = RuptureState(
                version=rupture_v + 5, t_ns=frames[-1].t_ns, r=[1, 0, 1],
                states=["intact", "a", "intact"], offsets_mm=[0.0] * 3,
            )  # fmt: skip
            put(ctl, fake)  # the controller declares muscle 2 ruptured
            time.sleep(1.0)
            assert applied() == start, "a read-only put moved the robot"
            assert (_status(up, "learner").rupture_version or 0) == rupture_v
            assert (_status(up, "gateway").rupture_version or 0) == rupture_v
            for i in range(20):  # the same commands from the controller identity do act
                put(ctl, command(20_000 + i))
                time.sleep(0.02)
            _until(lambda: applied() > start, 10, "the controller's commands to apply")
            with up.session("verifier") as ver:  # and the verifier's rupture state arrives
                put(ver, fake)
                _until(
                    lambda: _status(up, "gateway").rupture_version == fake.version, 10, "rupture"
                )
    finally:
        up.restart("controller")


def test_rmae_up_status_lines_report_restarts(system: Launcher, capsys) -> None:
    from cli.up import _print_statuses

    _print_statuses(system)
    err = capsys.readouterr().err
    assert "[learner] running, restarts 1, last exit -9" in err, err
    assert "INSECURE" not in err
