"""What a crash or a full disk leaves in the model-store: set aside, named, never loaded; nothing
stored before is lost."""

from __future__ import annotations

import subprocess

import pytest

from schemas.messages import SnapshotRequest
from services.model_store.core import ModelStoreCore
from services.model_store.store import ModelStore, StoreCorruptError, StoreFullError
from tests.model_store.test_store import _update


def test_the_sweep_sets_aside_leftovers_and_torn_pairs(tmp_path):
    store = ModelStore(tmp_path, "elbow1")
    store.save_latest(_update(1))
    good = store.snapshot(_update(1), "good", [1, 1, 1], t_ns=1)
    torn = store.snapshot(_update(2), "torn", [1, 1, 1], t_ns=2)
    (store.snap_dir / f"{torn.snapshot_id}.bin").write_bytes(b"half a model")
    (store.dir / ".latest.json.abc.tmp").write_bytes(b"{")  # an interrupted write
    (store.dir / "latest-v7.bin").write_bytes(b"never committed")
    (store.snap_dir / "0009-v9-orphan.bin").write_bytes(b"no metadata")
    core = ModelStoreCore.open(ModelStore(tmp_path, "elbow1"))  # the service opening the store
    aside = set(core.store.set_aside)
    assert aside == {".latest.json.abc.tmp", "latest-v7.bin", "0009-v9-orphan.bin",
                     f"{torn.snapshot_id}.json", f"{torn.snapshot_id}.bin"}  # fmt: skip
    assert len(list(core.store.torn_dir.iterdir())) == 5
    assert [s.snapshot_id for s in core.store.list()] == [good.snapshot_id]
    assert core.latest is not None and core.latest.version == 1
    assert core.detail()["set_aside"] == core.store.set_aside


def test_a_corrupt_newest_snapshot_gives_way_to_the_one_before(tmp_path):
    store = ModelStore(tmp_path, "elbow1")
    good = store.snapshot(_update(3), "good", [1, 1, 1], t_ns=1)
    bad = store.snapshot(_update(4), "bad", [1, 1, 1], t_ns=2)
    (store.snap_dir / f"{bad.snapshot_id}.bin").write_bytes(b"garbage")
    info, update = store.load_snapshot()
    assert info == good and update.version == 3
    assert f"{bad.snapshot_id}.bin" in store.set_aside
    with pytest.raises(StoreCorruptError):  # named, it is refused and never served
        ModelStore(tmp_path, "elbow1")._read_pair(store.torn_dir / bad.snapshot_id)


@pytest.fixture
def small_disk(tmp_path):
    mnt = tmp_path / "disk"
    mnt.mkdir()
    done = subprocess.run(["mount", "-t", "tmpfs", "-o", "size=256k", "tmpfs", str(mnt)],
                          capture_output=True, text=True)  # fmt: skip
    if done.returncode != 0:
        pytest.skip(f"no tmpfs to fill: {done.stderr.strip()}")
    yield mnt
    subprocess.run(["umount", str(mnt)], capture_output=True)


def test_a_full_disk_is_a_clear_error_and_loses_nothing(small_disk):
    store = ModelStore(small_disk, "elbow1")
    stored, snaps = 0, []
    with pytest.raises(StoreFullError, match="disk full.*unchanged"):
        for version in range(1, 1000):
            store.save_latest(_update(version))
            stored = version
            snaps.append(store.snapshot(_update(version), "fill", [1, 1, 1], t_ns=version))
    assert stored > 1
    again = ModelStore(small_disk, "elbow1")
    latest = again.latest()
    assert latest is not None and latest.version == stored
    for info in snaps:
        assert again.load_snapshot(info.snapshot_id)[1].version == info.model_version
    assert not list(small_disk.rglob(".*.tmp"))


def test_the_service_core_survives_a_full_disk(small_disk):
    core = ModelStoreCore.open(ModelStore(small_disk, "elbow1"))
    for version in range(1, 1000):
        core.on_model(_update(version))
        if core.disk_full:
            break
        core.on_snapshot(SnapshotRequest(reason="fill"))
        if core.disk_full:
            break
    assert core.disk_full == 1 and "disk full" in (core.last_write_error or "")
    assert core.latest is not None and core.latest.version == version  # still served
    reply = core.on_snapshot(SnapshotRequest(reason="full"))
    assert getattr(reply, "ok", True) is False and "disk full" in reply.error  # type: ignore[union-attr]
    kept = ModelStoreCore.open(ModelStore(small_disk, "elbow1")).latest
    assert kept is not None and kept.version in (version - 1, version)


def test_a_replayed_older_detector_window_does_not_replace_the_kept_one(tmp_path):
    from schemas.messages import DetectorState

    core = ModelStoreCore.open(ModelStore(tmp_path, "elbow1"))
    kept = DetectorState(t_ns=9, model_version=5, tension_n=[[15.0] * 3], length_mm=[[1.0] * 3])
    core.on_window(kept)
    core.on_window(kept.model_copy(update={"model_version": 2, "t_ns": 1}))
    assert core.window == kept and core.ignored["stale_window"] == 1
    newer = kept.model_copy(update={"model_version": 6})
    core.on_window(newer)
    assert ModelStoreCore.open(ModelStore(tmp_path, "elbow1")).window == newer
