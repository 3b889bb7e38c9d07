"""Model bytes and files: round trip, metadata, refusals."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from rmae import (
    RmaeChecksumError,
    RmaeFormatError,
    RmaeInputError,
    RmaeModel,
    RmaeRobotMismatchError,
)


def test_round_trip_keeps_weights_and_metadata(tmp_path: Path) -> None:
    m = RmaeModel.new("elbow1", 1, 3, seed=4)
    m.r = np.array([1, 0, 1], np.float32)
    m.version = 7
    back = RmaeModel.from_bytes(m.to_bytes(), expect_robot="elbow1", expect_dims=(1, 3))
    np.testing.assert_array_equal(back.net.flat, m.net.flat)
    assert (back.robot, back.D, back.M, back.version) == ("elbow1", 1, 3, 7)
    assert back.created == m.created
    np.testing.assert_array_equal(back.r, [1, 0, 1])
    path = m.save(tmp_path / "sub" / "model.rmae")
    assert [p.name for p in path.parent.iterdir()] == ["model.rmae"]  # no temp file left
    np.testing.assert_array_equal(RmaeModel.load(path, "elbow1").net.flat, m.net.flat)


def test_refuses_another_robot(tmp_path: Path) -> None:
    path = RmaeModel.new("arm5", 5, 10).save(tmp_path / "m.rmae")
    with pytest.raises(RmaeRobotMismatchError, match="arm5"):
        RmaeModel.load(path, expect_robot="elbow1")
    with pytest.raises(RmaeRobotMismatchError):
        RmaeModel.load(path, expect_dims=(1, 3))


@pytest.mark.parametrize("where", [-5, 40])
def test_refuses_a_corrupted_file(tmp_path: Path, where: int) -> None:
    path = RmaeModel.new("elbow1", 1, 3).save(tmp_path / "m.rmae")
    blob = bytearray(path.read_bytes())
    blob[where] ^= 0x01
    path.write_bytes(bytes(blob))
    with pytest.raises((RmaeChecksumError, RmaeFormatError)):
        RmaeModel.load(path)


def test_truncated_and_foreign_bytes() -> None:
    blob = RmaeModel.new("elbow1", 1, 3).to_bytes()
    with pytest.raises(RmaeChecksumError):
        RmaeModel.from_bytes(blob[:-4])
    with pytest.raises(RmaeFormatError):
        RmaeModel.from_bytes(b"not a model")


def test_bad_rupture_vector_is_refused() -> None:
    m = RmaeModel.new("elbow1", 1, 3)
    for bad in ([1, 2, 1], [1, 1], [0, 0, 0], [1, np.nan, 1]):
        with pytest.raises(RmaeInputError):
            RmaeModel("elbow1", m.net, np.asarray(bad, np.float32))
