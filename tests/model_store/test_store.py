"""The model-store's disk layer: atomic writes, checksums, snapshots, restore."""

from __future__ import annotations

import pytest

from rmae.model import RmaeModel
from schemas.messages import ModelUpdate
from services.model_store.store import ModelStore, SnapshotNotFoundError, StoreCorruptError


def _update(version: int, r=(1, 1, 1)) -> ModelUpdate:
    model = RmaeModel.new("elbow1", 1, 3, seed=version)
    model.version = version
    blob = model.to_bytes()
    return ModelUpdate(
        version=version,
        t_ns=version * 10,
        robot="elbow1",
        D=1,
        M=3,
        r=list(r),
        origin="online",
        blob=blob,
        sha256=ModelUpdate.digest(blob),
    )


def test_latest_roundtrip_and_empty(tmp_path):
    store = ModelStore(tmp_path, "elbow1")
    assert store.latest() is None
    store.save_latest(_update(3))
    store.save_latest(_update(4))
    got = store.latest()
    assert got is not None and got.version == 4 and got == _update(4)
    leftovers = [p.name for p in store.dir.iterdir() if p.name.endswith(".tmp")]
    assert leftovers == []


def test_corrupt_latest_is_refused(tmp_path):
    store = ModelStore(tmp_path, "elbow1")
    store.save_latest(_update(1))
    path = store.latest_data_path()
    assert path is not None and path.exists()
    data = bytearray(path.read_bytes())
    data[len(data) // 2] ^= 0xFF
    path.write_bytes(bytes(data))
    with pytest.raises(StoreCorruptError, match="checksum"):
        store.latest()


def test_snapshots_list_and_restore(tmp_path):
    store = ModelStore(tmp_path, "elbow1")
    with pytest.raises(SnapshotNotFoundError):
        store.load_snapshot()
    a = store.snapshot(_update(5), "rupture (a) of #2", [1, 0, 1], t_ns=100)
    b = store.snapshot(_update(9, (1, 1, 1)), "offset (b) of #2", [1, 1, 1], t_ns=200)
    assert [s.snapshot_id for s in store.list()] == [a.snapshot_id, b.snapshot_id]
    assert a.reason == "rupture (a) of #2" and a.r == [1, 0, 1] and a.model_version == 5
    info, upd = store.load_snapshot()
    assert info == b and upd.version == 9
    info, upd = store.load_snapshot(a.snapshot_id)
    assert upd == _update(5)
    with pytest.raises(SnapshotNotFoundError):
        store.load_snapshot("nope")


def test_corrupt_snapshot_is_refused(tmp_path):
    store = ModelStore(tmp_path, "elbow1")
    info = store.snapshot(_update(2), "x", [1, 1, 1], t_ns=0)
    (store.snap_dir / f"{info.snapshot_id}.bin").write_bytes(b"garbage")
    with pytest.raises(StoreCorruptError):
        store.load_snapshot(info.snapshot_id)


def test_the_detector_window_is_kept_on_disk_for_its_rupture_state(tmp_path):
    from schemas.messages import DetectorState, ReplyCode
    from schemas.robots import load_robot
    from services.model_store.core import ModelStoreCore
    from tests.system.busutil import rupture

    spec = load_robot("elbow1")
    core = ModelStoreCore.open(ModelStore(tmp_path, "elbow1"))
    assert core.on_kept_window(None).code is ReplyCode.NOT_FOUND
    core.on_rupture(rupture(spec, 2))
    window = DetectorState(
        t_ns=7, model_version=4, rupture_version=2, tension_n=[[15.0] * 3], length_mm=[[1.0] * 3]
    )
    core.on_window(window)
    again = ModelStoreCore.open(ModelStore(tmp_path, "elbow1"))  # a restarted store
    assert again.on_kept_window(None) == window
    again.on_rupture(rupture(spec, 3, broken=2))
    refused = again.on_kept_window(None)
    assert refused.code is ReplyCode.NOT_FOUND, "a window of the robot before the break"


def test_the_learner_s_samples_are_kept_on_disk_for_their_rupture_state(tmp_path):
    from schemas.messages import LearnerSamples, ReplyCode
    from schemas.robots import load_robot
    from services.model_store.core import ModelStoreCore
    from tests.system.busutil import rupture

    spec = load_robot("elbow1")
    core = ModelStoreCore.open(ModelStore(tmp_path, "elbow1"))
    assert core.on_kept_samples(None).code is ReplyCode.NOT_FOUND
    core.on_rupture(rupture(spec, 2))
    kept = LearnerSamples(
        t_ns=70, model_version=4, rupture_version=2, theta_rad=[[0.5], [0.9]],
        tension_n=[[15.0] * 3] * 2, length_mm=[[1.0] * 3, [2.0] * 3],
    )  # fmt: skip
    core.on_samples(kept)
    # a replayed store of an earlier model changes nothing
    core.on_samples(kept.model_copy(update={"model_version": 3, "t_ns": 90}))
    assert core.ignored["stale_samples"] == 1
    # the same model's store at an earlier plant time is taken: a restarted sim gateway starts
    # plant time again from 0
    later = kept.model_copy(
        update={
            "t_ns": 5,
            "theta_rad": [[0.5], [0.9], [1.1]],
            "tension_n": [[15.0] * 3] * 3,
            "length_mm": [[1.0] * 3] * 3,
        }
    )
    core.on_samples(later)
    assert core.samples == later
    kept = later
    again = ModelStoreCore.open(ModelStore(tmp_path, "elbow1"))  # a restarted store
    assert again.on_kept_samples(None) == kept
    again.on_rupture(rupture(spec, 3, broken=2))
    refused = again.on_kept_samples(None)
    assert refused.code is ReplyCode.NOT_FOUND, "samples of the robot before the break"


def test_a_rupture_state_that_changes_nothing_carries_the_kept_samples_and_window_over(tmp_path):
    """A (c) verdict bumps the version and changes no muscle: a learner or detector killed
    during that verification gets its kept data back under the new version (the kill matrix
    lost 9 samples there); a break does not carry them over."""
    from schemas.messages import DetectorState, LearnerSamples
    from schemas.robots import load_robot
    from services.model_store.core import ModelStoreCore
    from tests.system.busutil import rupture

    spec = load_robot("elbow1")
    core = ModelStoreCore.open(ModelStore(tmp_path, "elbow1"))
    core.on_rupture(rupture(spec, 2))
    samples = LearnerSamples(
        t_ns=70, model_version=4, rupture_version=2, theta_rad=[[0.5]],
        tension_n=[[15.0] * 3], length_mm=[[1.0] * 3],
    )  # fmt: skip
    window = DetectorState(t_ns=70, model_version=4, rupture_version=2,
                           tension_n=[[15.0] * 3], length_mm=[[1.0] * 3])  # fmt: skip
    core.on_samples(samples)
    core.on_window(window)
    core.on_rupture(rupture(spec, 3))  # (c): nothing changed
    got = core.on_kept_samples(None)
    assert got.rupture_version == 3 and got.theta_rad == samples.theta_rad
    assert core.on_kept_window(None).rupture_version == 3
    again = ModelStoreCore.open(ModelStore(tmp_path, "elbow1"))  # kept on disk as carried
    assert again.on_kept_samples(None).rupture_version == 3
    assert again.on_kept_window(None).rupture_version == 3
    again.on_rupture(rupture(spec, 4, broken=2))  # a break: another robot
    assert again.samples.rupture_version == 3
    assert again.on_kept_samples(None).code.name == "NOT_FOUND"
