"""An RMAE model: the network plus its metadata, with byte and file serialization.

The blob (``to_bytes``) is what travels on the bus in a model update and what a model file holds:
``b"RMAE"``, a little-endian uint32 header length, a UTF-8 JSON header, then the float32 weights.
The header carries robot, D, M, r, version, created and a sha256 over the header (without the
checksum field) and the weights, so a flipped byte anywhere is caught.
"""

from __future__ import annotations

import hashlib
import json
import os
import struct
from dataclasses import dataclass, field
from datetime import UTC, datetime
from pathlib import Path
from typing import Any

import numpy as np

from rmae import validate
from rmae.errors import (
    RmaeChecksumError,
    RmaeFormatError,
    RmaeInputError,
    RmaeRobotMismatchError,
)
from rmae.files import atomic_write
from rmae.net import RmaeNet

MAGIC = b"RMAE"
FORMAT_VERSION = 1


def _now() -> str:
    return datetime.now(UTC).isoformat(timespec="seconds")


@dataclass
class RmaeModel:
    """Network weights and what they were made for."""

    robot: str
    net: RmaeNet
    r: np.ndarray = field(default_factory=lambda: np.ones(0, dtype=np.float32))
    version: int = 0
    created: str = field(default_factory=_now)
    info: dict[str, Any] = field(default_factory=dict)

    def __post_init__(self) -> None:
        if not self.robot or not isinstance(self.robot, str):
            raise RmaeInputError("robot: a non-empty name is required")
        self.r = validate.rupture(self.r if self.r.size else None, self.M)

    @classmethod
    def new(cls, robot: str, D: int, M: int, seed: int = 0) -> RmaeModel:
        """An untrained model with torch-style random initial weights."""
        return cls(robot, RmaeNet.initialised(D, M, np.random.default_rng(seed)))

    @property
    def D(self) -> int:
        return self.net.D

    @property
    def M(self) -> int:
        return self.net.M

    def copy(self) -> RmaeModel:
        return RmaeModel(
            self.robot, self.net.copy(), self.r.copy(), self.version, self.created, dict(self.info)
        )

    def weights_nbytes(self) -> int:
        return int(self.net.flat.nbytes)

    # ----------------------------------------------------------------- bytes
    def _header(self) -> dict[str, Any]:
        return {
            "format": FORMAT_VERSION,
            "robot": self.robot,
            "D": self.D,
            "M": self.M,
            "r": [int(v) for v in self.r],
            "version": int(self.version),
            "created": self.created,
            "n_weights": int(self.net.flat.size),
            "dtype": "float32-le",
            "info": self.info,
        }

    def to_bytes(self) -> bytes:
        header = self._header()
        payload = self.net.flat.astype("<f4").tobytes()
        header["sha256"] = _digest(header, payload)
        head = json.dumps(header, sort_keys=True).encode()
        return MAGIC + struct.pack("<I", len(head)) + head + payload

    @classmethod
    def from_bytes(
        cls,
        blob: bytes,
        expect_robot: str | None = None,
        expect_dims: tuple[int, int] | None = None,
    ) -> RmaeModel:
        """Parse a blob; refuses another robot (or other D, M) and a checksum mismatch."""
        header, payload = _parse(blob)
        if expect_robot is not None and header["robot"] != expect_robot:
            raise RmaeRobotMismatchError(
                f"model is for robot {header['robot']!r}, expected {expect_robot!r}"
            )
        if expect_dims is not None and (header["D"], header["M"]) != tuple(expect_dims):
            raise RmaeRobotMismatchError(
                f"model has D={header['D']}, M={header['M']}, expected {expect_dims}"
            )
        flat = np.frombuffer(payload, dtype="<f4").astype(np.float32)
        net = RmaeNet(int(header["D"]), int(header["M"]), flat)
        return cls(
            header["robot"],
            net,
            np.asarray(header["r"], dtype=np.float32),
            int(header["version"]),
            str(header["created"]),
            dict(header.get("info", {})),
        )

    # ----------------------------------------------------------------- files
    def save(self, path: str | os.PathLike[str]) -> Path:
        """Write atomically (``rmae.files.atomic_write``)."""
        return atomic_write(path, self.to_bytes())

    @classmethod
    def load(
        cls,
        path: str | os.PathLike[str],
        expect_robot: str | None = None,
        expect_dims: tuple[int, int] | None = None,
    ) -> RmaeModel:
        return cls.from_bytes(Path(path).read_bytes(), expect_robot, expect_dims)


def _digest(header: dict[str, Any], payload: bytes) -> str:
    body = {k: v for k, v in header.items() if k != "sha256"}
    h = hashlib.sha256(json.dumps(body, sort_keys=True).encode())
    h.update(payload)
    return h.hexdigest()


def _parse(blob: bytes) -> tuple[dict[str, Any], bytes]:
    if not isinstance(blob, bytes | bytearray | memoryview):
        raise RmaeFormatError(f"model blob must be bytes, got {type(blob).__name__}")
    blob = bytes(blob)
    if len(blob) < 8 or blob[:4] != MAGIC:
        raise RmaeFormatError("not an RMAE model blob (bad magic)")
    (n,) = struct.unpack("<I", blob[4:8])
    try:
        header = json.loads(blob[8 : 8 + n].decode())
    except (UnicodeDecodeError, json.JSONDecodeError) as exc:
        raise RmaeChecksumError(f"model header unreadable: {exc}") from None
    if not isinstance(header, dict) or header.get("format") != FORMAT_VERSION:
        raise RmaeFormatError(f"unknown model format {header!r:.80}")
    payload = blob[8 + n :]
    if header.get("sha256") != _digest(header, payload):
        raise RmaeChecksumError("model checksum mismatch: the blob or file is corrupted")
    if len(payload) != 4 * int(header["n_weights"]):
        raise RmaeChecksumError("model payload has the wrong length")
    return header, payload
