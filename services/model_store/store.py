"""Models on disk: the latest model and named snapshots, written atomically with checksums.

Layout under ``root/<robot>/``: ``latest.bin`` + ``latest.json``, and ``snapshots/<id>.bin`` +
``snapshots/<id>.json``. A ``.bin`` is the codec's msgpack of a ``ModelUpdate``; its ``.json``
holds the file's sha256 and what the snapshot is (version, reason, r, time). Every file is written
to a temporary name, fsynced and renamed, so a crash leaves either the old or the new file. A file
whose checksum does not match is refused with ``StoreCorruptError`` and never served.
"""

from __future__ import annotations

import hashlib
import json
import re
from pathlib import Path

from rmae.files import atomic_write
from schemas.codec import BusDecodeError, decode, encode
from schemas.messages import ModelUpdate, SnapshotInfo


class StoreCorruptError(RuntimeError):
    """A stored file is missing its metadata, or its checksum does not match."""


class SnapshotNotFoundError(KeyError):
    """No snapshot with that id (or none at all)."""


def _slug(text: str) -> str:
    return re.sub(r"[^a-z0-9]+", "-", text.lower()).strip("-")[:40] or "snapshot"


class ModelStore:
    """The model files of one robot."""

    def __init__(self, root: Path | str, robot: str) -> None:
        self.dir = Path(root) / robot
        self.snap_dir = self.dir / "snapshots"
        self.robot = robot

    # --- writing ---------------------------------------------------------------------------
    def _write_pair(self, stem: Path, update: ModelUpdate, meta: dict[str, object]) -> None:
        data = encode(update)
        meta = {**meta, "file_sha256": hashlib.sha256(data).hexdigest(), "bytes": len(data)}
        atomic_write(stem.with_suffix(".bin"), data)
        # the metadata goes last: a pair without its .json is never read as valid
        atomic_write(stem.with_suffix(".json"), json.dumps(meta, sort_keys=True).encode())

    def save_latest(self, update: ModelUpdate) -> None:
        meta = {"model_version": update.version, "t_ns": update.t_ns, "r": list(update.r)}
        self._write_pair(self.dir / "latest", update, meta)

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
        self._write_pair(self.snap_dir / snap_id, update, info.model_dump())
        return info

    # --- reading ---------------------------------------------------------------------------
    def _read_pair(self, stem: Path) -> tuple[ModelUpdate, dict[str, object]]:
        bin_path, meta_path = stem.with_suffix(".bin"), stem.with_suffix(".json")
        if not meta_path.exists() or not bin_path.exists():
            raise StoreCorruptError(f"{stem}: missing .bin or .json")
        try:
            meta = json.loads(meta_path.read_text())
        except (OSError, ValueError) as exc:
            raise StoreCorruptError(f"{meta_path}: unreadable metadata: {exc}") from None
        data = bin_path.read_bytes()
        if hashlib.sha256(data).hexdigest() != meta.get("file_sha256"):
            raise StoreCorruptError(f"{bin_path}: checksum mismatch")
        try:
            update = decode(data, ModelUpdate, key=str(bin_path))
        except BusDecodeError as exc:
            raise StoreCorruptError(f"{bin_path}: {exc}") from None
        return update, meta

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
                meta.pop("file_sha256", None)
                meta.pop("bytes", None)
                out.append(SnapshotInfo.model_validate(meta))
            except (OSError, ValueError):
                continue
        return out

    def load_snapshot(self, snapshot_id: str | None = None) -> tuple[SnapshotInfo, ModelUpdate]:
        snaps = self.list()
        if not snaps:
            raise SnapshotNotFoundError("the store holds no snapshot")
        if snapshot_id is None:
            info = snaps[-1]
        else:
            found = [s for s in snaps if s.snapshot_id == snapshot_id]
            if not found:
                raise SnapshotNotFoundError(f"no snapshot {snapshot_id!r}")
            info = found[0]
        update, _ = self._read_pair(self.snap_dir / info.snapshot_id)
        return info, update
