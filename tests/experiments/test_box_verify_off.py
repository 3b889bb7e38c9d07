"""``--verify off``: the services of the system without verification (the box task's second arm).

The learner acts on no alarm (it keeps learning, also on frames the guard calls suspect), and the
verifier, on a real loopback bus, answers an alarm with no pull test and refuses a manual one, so
r is never sent.
"""

from __future__ import annotations

import threading
import time

from bus import request
from experiments.harness.run import verify_env
from hw_gateway.service import GatewayService
from hw_gateway.settings import GatewaySettings
from rmae.model import RmaeModel
from schemas import keys
from schemas.messages import AnomalyReport, Reply, RuptureState, VerifyRequest
from schemas.robots import load_robot
from services.learner.core import LearnerCore
from services.verifier.service import VerifierService, VerifierSettings
from tests.system.busutil import Collector, bus, frame, model_update, put, put_until, running, wait

SPEC = load_robot("elbow1")


def _learner(verify: bool) -> LearnerCore:
    core = LearnerCore(SPEC, verify=verify)
    m = RmaeModel.new(SPEC.name, SPEC.D, SPEC.M)
    m.version = 1
    core.set_model(m)
    return core


def _alarm(seq: int) -> AnomalyReport:
    return AnomalyReport(
        answers_seq=seq,
        t_ns=seq * 10_000_000,
        d=[0.0, 80.0, 0.0],
        flagged=[2],
        guard=[2],
        suspect=[2],
        threshold=30.0,
    )


def test_without_verification_an_alarm_neither_pauses_nor_drops_a_sample():
    for verify, stored in ((True, 0), (False, 1)):
        core = _learner(verify)
        for seq in range(25):
            core.on_frame(frame(SPEC, seq, theta=0.5, f=20.0))
        taken = core.pending[0][0]
        core.on_anomaly(_alarm(taken))
        d = core.detail()
        assert d["n_samples"] == stored, verify
        assert d["paused"] is verify and d["verify"] is verify


def test_the_off_switch_reaches_both_services_settings():
    assert verify_env(True) == {}
    env = verify_env(False)
    assert env == {"RMAE_VERIFIER_VERIFY": "off", "RMAE_LEARNER_VERIFY": "off"}


def test_without_verification_the_verifier_never_sends_r():
    with bus() as (ep, session):
        gs = GatewaySettings(
            robot="elbow1", zenoh_connect=[ep], backend={"kind": "mirror"}, watchdog_timeout_s=10.0
        )
        gw = GatewayService(gs)
        t = threading.Thread(target=gw.run, daemon=True)
        t.start()
        try:
            assert wait(lambda: gw.core.frames > 10, 20)
            settings = VerifierSettings(
                robot="elbow1", zenoh_connect=[ep], store_wait_s=0.2, verify=False
            )
            svc = VerifierService(settings)
            with running(svc):
                states = Collector(session, keys.rupture("elbow1"), RuptureState)
                assert put_until(
                    session,
                    keys.model("elbow1"),
                    model_update(SPEC, 1),
                    lambda: svc.core.model is not None,
                )
                for seq in range(20):
                    put(session, keys.anomaly("elbow1"), _alarm(seq))
                assert wait(lambda: svc.core.counts["alarms_ignored"] >= 20, 10)
                reply = request(
                    session,
                    keys.svc("elbow1", "verifier", "verify"),
                    VerifyRequest(muscles=[2]),
                    Reply,
                    timeout_s=10.0,
                )
                assert not reply.ok and "verification is off" in (reply.error or "")
                time.sleep(0.5)
                assert all(s.version == 0 for s in states.got) and svc.core.state.version == 0
                assert svc.core.phase == "idle" and svc.status_detail()["verify"] is False
                assert gw.core.arbiter.authority.holder == "controller"
        finally:
            gw.stop()
            t.join(10)
