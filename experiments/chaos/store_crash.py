"""The model-store killed mid-write, and the model-store on a disk that fills up.

Crash trials: a writer process (``python -m experiments.chaos.store_writer ROOT``) saves the
latest model and takes snapshots through the real ``ModelStore`` without pause, printing each
commit; it is SIGKILLed at a random moment, then the store is opened as the service opens it
(``ModelStoreCore.open``: the sweep first). A trial is intact when the latest model loads at a
version no older than the last one acknowledged, every acknowledged snapshot loads, and the
newest snapshot loads; a torn trial is one whose sweep set something aside.

Full disk: the store on a small tmpfs is fed models until the disk refuses one; the refusal
must be a ``StoreFullError`` naming what was not written, the service's core must go on (the
refusal counted), and everything stored before must still load.
"""

from __future__ import annotations

import random
import shutil
import signal
import subprocess
import sys
import tempfile
import time
from pathlib import Path
from typing import Any

from schemas.messages import SnapshotRequest
from services.model_store.core import ModelStoreCore
from services.model_store.store import ModelStore, SnapshotNotFoundError, StoreCorruptError

ROBOT = "elbow1"


def crash_trials(n: int, seed: int = 0, work: Path | None = None) -> dict[str, Any]:
    """``n`` SIGKILLs at random moments of a writing model-store; the counts of chaos.json."""
    rng = random.Random(seed)
    work = Path(tempfile.mkdtemp(prefix="rmae-store-crash-", dir=work))
    trials = []
    try:
        root = work / "models"
        for k in range(n):
            trials.append(_one_crash(root, rng.uniform(0.02, 0.4), k))
    finally:
        shutil.rmtree(work, ignore_errors=True)
    return {
        "trials": n,
        "intact": sum(t["intact"] for t in trials),
        "torn_detected": sum(t["torn"] for t in trials),
        "torn_loaded": sum(t["torn_loaded"] for t in trials),
        "set_aside": sorted({name for t in trials for name in t["set_aside"]})[:20],
        "failures": [t for t in trials if not t["intact"]][:5],
    }


def _one_crash(root: Path, after_s: float, k: int) -> dict[str, Any]:
    cmd = [sys.executable, "-m", "experiments.chaos.store_writer", str(root), str(k)]
    proc = subprocess.Popen(cmd, stdout=subprocess.PIPE, text=True, bufsize=1)
    assert proc.stdout is not None
    first = proc.stdout.readline()  # "ready": imports done, writing starts now
    if not first.startswith("ready"):
        proc.kill()
        proc.wait()
        raise RuntimeError(f"the store writer did not start: {first!r}")
    time.sleep(after_s)
    proc.send_signal(signal.SIGKILL)
    proc.wait()
    acked = [line.split() for line in proc.stdout.read().splitlines() if line.strip()]
    latest_acked = max((int(a[1]) for a in acked if a[0] == "latest"), default=-1)
    snaps_acked = [a[1] for a in acked if a[0] == "snapshot"]
    core = ModelStoreCore.open(ModelStore(root, ROBOT))
    store = core.store
    problems = []
    if core.latest is None or core.latest.version < latest_acked:
        have = None if core.latest is None else core.latest.version
        problems.append(f"latest v{have} after v{latest_acked} was acknowledged")
    listed = {s.snapshot_id for s in store.list()}
    for sid in snaps_acked:
        if sid not in listed:
            problems.append(f"acknowledged snapshot {sid} missing")
    torn_loaded = 0
    try:
        info, update = store.load_snapshot()
        if update.sha256 != info.sha256:
            torn_loaded += 1
            problems.append(f"snapshot {info.snapshot_id} loaded with the wrong model")
    except (SnapshotNotFoundError, StoreCorruptError) as exc:
        problems.append(f"newest snapshot does not load: {exc}")
    return {
        "after_s": round(after_s, 3),
        "intact": not problems,
        "torn": bool(store.set_aside),
        "torn_loaded": torn_loaded,
        "set_aside": list(store.set_aside),
        "problems": problems,
    }


def full_disk(size_kib: int = 384, work: Path | None = None) -> dict[str, Any]:
    """Fill a ``size_kib`` tmpfs with models; what the store does when it refuses one."""
    from experiments.chaos.store_writer import model_update

    mnt = Path(tempfile.mkdtemp(prefix="rmae-store-full-", dir=work))
    mounted = subprocess.run(
        ["mount", "-t", "tmpfs", "-o", f"size={size_kib}k", "tmpfs", str(mnt)],
        capture_output=True,
        text=True,
    )
    if mounted.returncode != 0:
        shutil.rmtree(mnt, ignore_errors=True)
        return {"available": False, "why": f"tmpfs mount refused: {mounted.stderr.strip()}"}
    try:
        return _fill(mnt, model_update)
    finally:
        subprocess.run(["umount", str(mnt)], capture_output=True)
        shutil.rmtree(mnt, ignore_errors=True)


def _fill(mnt: Path, model_update: Any) -> dict[str, Any]:
    core = ModelStoreCore.open(ModelStore(mnt, ROBOT))
    stored_version, snaps, version = None, [], 0
    while core.disk_full == 0 and version < 10_000:
        version += 1
        update = model_update(version)
        core.on_model(update)
        if core.disk_full:
            break
        stored_version = version
        if version % 3 == 0:
            info = core.on_snapshot(SnapshotRequest(reason=f"fill {version}"))
            if core.disk_full:
                break
            snaps.append(info.snapshot_id)  # type: ignore[union-attr]
    again = ModelStoreCore.open(ModelStore(mnt, ROBOT))  # a restarted store on the full disk
    latest = again.latest
    loads = []
    for sid in snaps:
        try:
            again.store.load_snapshot(sid)
            loads.append(sid)
        except (SnapshotNotFoundError, StoreCorruptError):
            pass
    error = core.last_write_error or ""
    return {
        "available": True,
        "models_before_full": stored_version,
        "error": error,
        "clear_error": "disk full" in error and "unchanged" in error,
        "latest_after": None if latest is None else latest.version,
        "snapshots_stored": len(snaps),
        "snapshots_load": len(loads),
        "lost": (0 if latest is not None and latest.version == stored_version else 1)
        + (len(snaps) - len(loads)),
        "leftover_tmp": len(list(mnt.rglob(".*.tmp"))),
    }
