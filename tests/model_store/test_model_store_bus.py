"""The model-store process over a real loopback zenoh session: latest, snapshot on (a), restart."""

from __future__ import annotations

from bus import request
from schemas import keys
from schemas.messages import (
    KeptRuptureRequest,
    LatestModelRequest,
    ModelUpdate,
    RuptureState,
    SnapshotList,
    SnapshotListRequest,
)
from schemas.robots import load_robot
from services.model_store.service import ModelStoreService, ModelStoreSettings
from tests.system.busutil import (
    bus,
    model_update,
    put,
    put_until,
    reject_all_bad,
    running,
    rupture,
    serve_spec,
    wait,
)

SPEC = load_robot("elbow1")


def _svc(ep, root):
    return ModelStoreService(ModelStoreSettings(robot="elbow1", zenoh_connect=[ep], root=root))


def test_keeps_models_snapshots_on_rupture_and_survives_a_restart(tmp_path):
    k = lambda op: keys.svc("elbow1", "model_store", op)  # noqa: E731
    sent = model_update(SPEC, 2)  # one object: a model's blob carries its creation time
    with bus() as (ep, session):
        serve_spec(session, SPEC)
        with running(_svc(ep, tmp_path)) as svc:
            assert put_until(session, keys.model("elbow1"), sent, lambda: svc.latest is not None)
            assert reject_all_bad(
                session, SPEC, "model_store", {"model": ModelUpdate, "rupture": RuptureState}
            )
            put(session, keys.rupture("elbow1"), rupture(SPEC, 1, broken=2))
            assert wait(lambda: svc.snapshots_taken == 1, 20.0)  # a snapshot is a write + fsync
            snaps = request(session, k("list"), SnapshotListRequest(), SnapshotList, timeout_s=10.0)
            assert [s.r for s in snaps.snapshots] == [[1, 0, 1]]
            assert snaps.snapshots[0].model_version == 2
        with running(_svc(ep, tmp_path)):
            # its request handlers are declared just after its status: ask until they answer
            got: list[ModelUpdate] = []
            assert wait(
                lambda: (
                    got.append(
                        request(
                            session, k("latest"), LatestModelRequest(), ModelUpdate, timeout_s=0.5
                        )
                    )
                    or got
                ),
                20.0,
            )
            latest = got[0]
            assert latest.version == 2 and latest == sent
            kept = request(
                session, k("rupture"), KeptRuptureRequest(), RuptureState, timeout_s=10.0
            )
            assert kept.version == 1 and kept.states[1] == "a"
