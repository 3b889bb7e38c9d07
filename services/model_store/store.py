"""Models on disk: the latest model and named snapshots, written atomically with checksums.

Layout under ``root/<robot>/``: ``latest.json`` naming ``latest-v<version>.bin``, and
``snapshots/<id>.bin`` + ``snapshots/<id>.json``. A ``.bin`` is the codec's msgpack of a
``ModelUpdate``; its ``.json`` holds the file's name and sha256 and what the snapshot is
(version, reason, r, time). Every file is written to a temporary name, fsynced and renamed, the
data first and the metadata last: the metadata's rename is the commit, so a crash at any point
leaves the previous pair whole (the latest model's new data goes under a new name, never over
the file the current metadata names). A disk that fills up raises ``StoreFullError`` and changes
nothing already stored.

A file whose checksum does not match is refused with ``StoreCorruptError`` and never served.
``sweep()`` (run when the store opens) sets aside under ``torn/`` what a crash or a bad disk
left: temporary files, data without its metadata, pairs that fail their checksum; each is named
in the log and counted.
"""

from __future__ import annotations

import builtins
import errno
import hashlib
import json
import logging
import re
import time
from pathlib import Path

from rmae.files import atomic_write
from schemas.codec import BusDecodeError, decode, encode
from schemas.messages import ModelUpdate, SnapshotInfo

log = logging.getLogger("services.model_store")
# errors of a disk that cannot take more data
DISK_FULL = frozenset({errno.ENOSPC, errno.EDQUOT, errno.EFBIG})


class StoreCorruptError(RuntimeError):
    """A stored file is missing its metadata, or its checksum does not match."""


class StoreFullError(OSError):
    """The disk is full: the write was not made, and what was stored before is unchanged."""


class SnapshotNotFoundError(KeyError):
    """No snapshot with that id (or none at all)."""


def _slug(text: str) -> str:
    return re.sub(r"[^a-z0-9]+", "-", text.lower()).strip("-")[:40] or "snapshot"


class ModelStore:
    """The model files of one robot."""

    def __init__(self, root: Path | str, robot: str) -> None:
        self.dir = Path(root) / robot
        self.snap_dir = self.dir / "snapshots"
        self.torn_dir = self.dir / "torn"
        self.robot = robot
        self.set_aside: list[str] = []  # what sweep() and failed reads moved to torn/

    # --- writing ---------------------------------------------------------------------------
    def _write_pair(
        self, stem: Path, update: ModelUpdate, meta: dict[str, object], bin_name: str
    ) -> None:
        data = encode(update)
        meta = {
            **meta,
            "file": bin_name,
            "file_sha256": hashlib.sha256(data).hexdigest(),
            "bytes": len(data),
        }
        try:
            atomic_write(stem.parent / bin_name, data)
            # the metadata goes last: its rename commits the pair
            atomic_write(stem.with_suffix(".json"), json.dumps(meta, sort_keys=True).encode())
        except OSError as exc:
            if exc.errno in DISK_FULL:
                raise StoreFullError(
                    exc.errno,
                    f"{stem}: disk full, {len(data)} bytes not written ({exc.strerror}); "
                    "the models stored before are unchanged",
                ) from exc
            raise

    def save_latest(self, update: ModelUpdate) -> None:
        meta = {"model_version": update.version, "t_ns": update.t_ns, "r": list(update.r)}
        name = f"latest-v{update.version}.bin"
        self._write_pair(self.dir / "latest", update, meta, name)
        for old in self.dir.glob("latest-v*.bin"):  # committed: older data is not named any more
            if old.name != name:
                old.unlink(missing_ok=True)

    def snapshot(self, update: ModelUpdate, reason: str, r: list[int], t_ns: int) -> SnapshotInfo:
        n = len(self.list())
        snap_id = f"{n:04d}-v{update.version}-{_slug(reason)}"
        info = SnapshotInfo(
            snapshot_id=snap_id,
            model_version=update.version,
            t_ns=t_ns,
            reason=reason,
            r=[int(x) for x in r],
            sha256=update.sha256,
        )
        self._write_pair(self.snap_dir / snap_id, update, info.model_dump(), f"{snap_id}.bin")
        return info

    # --- reading ---------------------------------------------------------------------------
    def _read_pair(self, stem: Path) -> tuple[ModelUpdate, dict[str, object]]:
        meta_path = stem.with_suffix(".json")
        if not meta_path.exists():
            raise StoreCorruptError(f"{stem}: missing .json")
        try:
            meta = json.loads(meta_path.read_text())
        except (OSError, ValueError) as exc:
            raise StoreCorruptError(f"{meta_path}: unreadable metadata: {exc}") from None
        bin_path = stem.parent / str(meta.get("file") or f"{stem.name}.bin")
        if not bin_path.exists():
            raise StoreCorruptError(f"{stem}: missing {bin_path.name}")
        data = bin_path.read_bytes()
        if hashlib.sha256(data).hexdigest() != meta.get("file_sha256"):
            raise StoreCorruptError(f"{bin_path}: checksum mismatch")
        try:
            update = decode(data, ModelUpdate, key=str(bin_path))
        except BusDecodeError as exc:
            raise StoreCorruptError(f"{bin_path}: {exc}") from None
        return update, meta

    def latest_data_path(self) -> Path | None:
        """The file holding the latest model's data (None when nothing is stored)."""
        try:
            meta = json.loads((self.dir / "latest.json").read_text())
        except (OSError, ValueError):
            return None
        return self.dir / str(meta.get("file") or "latest.bin")

    def latest(self) -> ModelUpdate | None:
        """The latest saved model, None when there is none; raises if it is corrupt."""
        if not (self.dir / "latest.json").exists():
            return None
        return self._read_pair(self.dir / "latest")[0]

    def list(self) -> list[SnapshotInfo]:
        """Valid snapshots, oldest first (corrupt ones are left out)."""
        out = []
        for meta_path in sorted(self.snap_dir.glob("*.json")):
            try:
                meta = json.loads(meta_path.read_text())
                for extra in ("file", "file_sha256", "bytes"):
                    meta.pop(extra, None)
                out.append(SnapshotInfo.model_validate(meta))
            except (OSError, ValueError):
                continue
        return out

    def load_snapshot(self, snapshot_id: str | None = None) -> tuple[SnapshotInfo, ModelUpdate]:
        """A named snapshot (raises if it is corrupt), or the newest one that loads: a corrupt
        newer one is set aside and the one before it served."""
        snaps = self.list()
        if not snaps:
            raise SnapshotNotFoundError("the store holds no snapshot")
        if snapshot_id is not None:
            found = [s for s in snaps if s.snapshot_id == snapshot_id]
            if not found:
                raise SnapshotNotFoundError(f"no snapshot {snapshot_id!r}")
            snaps = found
        for info in reversed(snaps):
            stem = self.snap_dir / info.snapshot_id
            try:
                update, _ = self._read_pair(stem)
                return info, update
            except StoreCorruptError as exc:
                self._set_aside([stem.with_suffix(".json"), stem.with_suffix(".bin")], str(exc))
                if snapshot_id is not None:
                    raise
        raise SnapshotNotFoundError("no snapshot in the store loads (corrupt ones set aside)")

    # --- what a crash left -----------------------------------------------------------------
    def sweep(self) -> builtins.list[str]:
        """Set aside temporary files, data without metadata and pairs that fail their checksum;
        returns the names moved to ``torn/`` by this call."""
        before = len(self.set_aside)
        for folder in (self.dir, self.snap_dir):
            for tmp in folder.glob(".*.tmp"):
                self._set_aside([tmp], "temporary file of an interrupted write")
        referenced = self.latest_data_path()
        for data in self.dir.glob("latest-v*.bin"):
            if data != referenced:
                self._set_aside([data], "latest data never committed by its metadata")
        if (self.dir / "latest.json").exists():
            try:
                self._read_pair(self.dir / "latest")
            except StoreCorruptError as exc:
                self._set_aside([self.dir / "latest.json", *filter(None, [referenced])], str(exc))
        for data in self.snap_dir.glob("*.bin"):
            if not data.with_suffix(".json").exists():
                self._set_aside([data], "snapshot data without its metadata")
        for meta in self.snap_dir.glob("*.json"):
            stem = meta.with_suffix("")
            try:
                self._read_pair(stem)
            except StoreCorruptError as exc:
                self._set_aside([meta, stem.with_suffix(".bin")], str(exc))
        return self.set_aside[before:]

    def _set_aside(self, paths: builtins.list[Path], why: str) -> None:
        self.torn_dir.mkdir(parents=True, exist_ok=True)
        stamp = time.strftime("%Y%m%dT%H%M%S") + f"-{time.time_ns() % 10**9:09d}"
        for path in paths:
            if not path.exists():
                continue
            dest = self.torn_dir / f"{stamp}-{len(self.set_aside):03d}-{path.name.lstrip('.')}"
            path.replace(dest)
            self.set_aside.append(path.name)
            log.error("set aside %s as %s: %s", path, dest.name, why)
