"""The learner process: initial training without a store, the latched model, bad payloads."""

from __future__ import annotations

import numpy as np

from schemas import keys
from schemas.codec import decode
from schemas.messages import AnomalyReport, ModelUpdate, RuptureState, SensorFrame
from schemas.robots import load_robot
from services.learner.service import LearnerService, LearnerSettings
from tests.system.busutil import (
    bus,
    get_status,
    put,
    put_until,
    reject_all_bad,
    running,
    rupture,
    serve_spec,
    wait,
)

SPEC = load_robot("elbow1")


def test_trains_when_no_store_publishes_latched_and_rejects_bad_payloads(caplog):
    caplog.set_level("INFO", logger="services.learner")
    with bus() as (ep, session):
        serve_spec(session, SPEC)
        settings = LearnerSettings(
            robot="elbow1",
            zenoh_connect=[ep],
            init_epochs=2,
            init_samples=500,
            store_wait_s=0.5,
            online_lr=5e-4,
        )
        svc = LearnerService(settings)
        with running(svc):
            assert wait(lambda: get_status(session, "elbow1", "learner").model_version == 1, 60)
            st = get_status(session, "elbow1", "learner")
            assert st.detail["phase"] == "online"
            assert st.detail["progress"]["epoch"] == st.detail["progress"]["epochs"] == 2
            # a late joiner gets the current model by asking: the key is latched (asked again
            # while no reply came: on a loaded machine one get can time out)
            replies: list = []
            assert wait(
                lambda: replies.extend(session.get(keys.model("elbow1"), timeout=2.0)) or replies,
                20,
            )
            latched = decode(replies[0].ok.payload.to_bytes(), ModelUpdate, key="model")
            assert latched.version == 1 and latched.origin == "initial"
            assert reject_all_bad(
                session,
                SPEC,
                "learner",
                {"sensors": SensorFrame, "anomaly": AnomalyReport, "rupture": RuptureState},
            )
            assert svc.core.model.version == 1
            assert svc.core.learner.params.lr == 5e-4  # the setting reaches the online updates
            assert "Adam lr 0.0005, extra row none" in caplog.text  # and the log says so
            assert put_until(
                session,
                keys.rupture("elbow1"),
                rupture(SPEC, 1, broken=2),
                lambda: svc.core.detail()["rupture_aware"],
            )
            anomaly = AnomalyReport(
                answers_seq=1, t_ns=0, d=[0.0, 99.0, 0.0], flagged=[2], threshold=30.0
            )
            put(session, keys.anomaly("elbow1"), anomaly)
            assert wait(lambda: get_status(session, "elbow1", "learner").detail["paused"])


def test_initial_training_defaults_are_rmaes():
    """The learner trains what the experiment and the system tests' models are trained with:
    from fewer geometric samples, relearning after a rupture ended 3-5x worse in the demo."""
    from rmae import InitParams

    s = LearnerSettings(robot="elbow1")
    assert (s.init_samples, s.init_epochs) == (InitParams().n_samples, InitParams().epochs)


def test_online_step_size_comes_from_the_environment_and_bad_values_are_refused(monkeypatch):
    import pydantic
    import pytest

    monkeypatch.setenv("RMAE_LEARNER_ONLINE_LR", "3e-4")
    assert LearnerSettings(robot="elbow1").online_lr == 3e-4
    for bad in ("0", "-1e-3", "nan", "2"):
        monkeypatch.setenv("RMAE_LEARNER_ONLINE_LR", bad)
        with pytest.raises(pydantic.ValidationError):
            LearnerSettings(robot="elbow1")


def test_a_restarted_learner_takes_back_its_samples_from_the_model_store(tmp_path):
    """The learner's sample store reaches the model-store as it grows; a learner started anew
    (a crash, a restart) takes the model and those samples back and does not train."""
    from services.model_store.service import ModelStoreService, ModelStoreSettings
    from tests.system.busutil import frame, model_update

    def learner(ep: str) -> LearnerService:
        return LearnerService(
            LearnerSettings(robot="elbow1", zenoh_connect=[ep], store_wait_s=5.0, init_epochs=1)
        )

    with bus() as (ep, session):
        serve_spec(session, SPEC)
        store = ModelStoreService(
            ModelStoreSettings(robot="elbow1", zenoh_connect=[ep], root=tmp_path)
        )
        with running(store):
            state = rupture(SPEC, 0)
            sent = model_update(SPEC, 2)
            assert put_until(session, keys.model("elbow1"), sent, lambda: store.latest is not None)
            assert put_until(
                session,
                keys.rupture("elbow1"),
                state,
                lambda: store.core.rupture is not None,
            )
            with running(learner(ep)) as first:
                assert wait(lambda: first.core is not None and first.core.model_version == 2, 20)
                assert put_until(
                    session, keys.rupture("elbow1"), state, lambda: first.core.rupture is not None
                )
                seq = 0
                for k in range(3):  # three still postures: one sample each
                    for _ in range(25):
                        put(session, keys.sensors("elbow1"), frame(SPEC, seq, theta=0.3 + 0.4 * k))
                        seq += 1
                    assert wait(lambda: first.core.pending or first.core.learner.n_samples > k)  # noqa: B023
                    clean = AnomalyReport(
                        answers_seq=seq - 1, t_ns=seq, d=[0.0] * 3, flagged=[], threshold=30.0
                    )
                    put(session, keys.anomaly("elbow1"), clean)
                    assert wait(lambda: first.core.learner.n_samples == k + 1)  # noqa: B023
                kept = lambda: store.core.samples  # noqa: E731
                assert wait(lambda: kept() is not None and len(kept().theta_rad) == 3)
                before = first.core.learner.samples()
            with running(learner(ep)) as second:
                assert wait(lambda: second.core is not None and second.core.model_version == 2, 20)
                assert put_until(
                    session, keys.rupture("elbow1"), state, lambda: second.core.rupture is not None
                )
                assert wait(lambda: second.core.learner.n_samples == 3, 10)
                st = get_status(session, "elbow1", "learner")
                assert st.detail["stored_samples_loaded"] == 1 and st.detail["phase"] == "online"
                assert "training" not in st.detail["progress"] and st.detail["progress"] == {}
                after = second.core.learner.samples()
                for a, b in zip(before, after, strict=True):
                    np.testing.assert_allclose(a, b, atol=1e-4)
