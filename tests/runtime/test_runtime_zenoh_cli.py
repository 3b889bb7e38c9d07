"""The zenoh-cli codec plugin: unit behaviour, registration, and the real ``zenoh`` command."""

from __future__ import annotations

import json
import shutil
import subprocess
import sys
from importlib.metadata import entry_points
from pathlib import Path

import msgpack
import pytest

from bus import ServiceBase
from bus.zenoh_cli_codec import decode_msgpack, decode_rmae, encode_msgpack
from schemas import codec, keys
from schemas import messages as m

BLOB = bytes(range(200))


def _model() -> m.ModelUpdate:
    return m.ModelUpdate(
        version=2,
        t_ns=1,
        robot="toy",
        D=1,
        M=3,
        r=[1, 1, 1],
        origin="online",
        blob=BLOB,
        sha256=m.ModelUpdate.digest(BLOB),
    )


def test_msgpack_decoder_prints_one_json_line() -> None:
    line = decode_msgpack("rmae/toy/model", codec.encode(_model()))
    assert "\n" not in line
    obj = json.loads(line)
    assert obj["version"] == 2 and obj["blob"] == {"$bytes": 200, "sha256": _model().sha256}
    assert json.loads(decode_msgpack("k", msgpack.packb({"b": b"\x01"}, use_bin_type=True))) == {
        "b": {"$base64": "AQ=="}
    }
    with pytest.raises(ValueError):  # zenoh-cli logs a failing decoder and skips the sample
        decode_msgpack("k", b"\xc1")


def test_rmae_decoder_validates_by_key() -> None:
    good = json.loads(decode_rmae("rmae/toy/model", codec.encode(_model())))
    assert good["schema"] == "rmae.ModelUpdate" and good["value"]["origin"] == "online"
    bad = json.loads(decode_rmae("rmae/toy/sensors", codec.encode(_model())))
    assert bad["schema"] == "rmae.SensorFrame" and "rejected" in bad["error"]
    status = json.loads(decode_rmae("rmae/toy/svc/x/status", codec.encode(m.Status(service="x"))))
    assert status["value"]["service"] == "x"
    other = json.loads(decode_rmae("elsewhere/k", msgpack.packb([1, 2])))
    assert other == {"schema": None, "value": [1, 2]}
    assert msgpack.unpackb(encode_msgpack("k", '{"a": [1, 2.5]}')) == {"a": [1, 2.5]}


def test_plugins_are_registered() -> None:
    names = {ep.name: ep.value for ep in entry_points(group="zenoh_cli.codecs.decoders")}
    assert names.get("msgpack") == "bus.zenoh_cli_codec:decode_msgpack"
    assert names.get("rmae") == "bus.zenoh_cli_codec:decode_rmae"


class Holder(ServiceBase):
    name = "holder"
    spec_from_bus = False

    def setup(self) -> None:
        self.latched(keys.model(self.robot), m.ModelUpdate).put(_model())


def test_zenoh_command_decodes_bus_values(make_settings, endpoint) -> None:
    exe = Path(sys.executable).parent / "zenoh"
    if not exe.exists():
        exe = Path(shutil.which("zenoh") or "")
    if not exe.is_file():
        pytest.skip("zenoh-cli is not installed (dev extra)")
    base = [
        str(exe),
        "--mode",
        "client",
        "--connect",
        endpoint,
        "--cfg",
        "scouting/multicast/enabled:false",
    ]
    with Holder(make_settings()):
        out = subprocess.run(
            [*base, "get", "-s", "rmae/toy/**", "--decoder", "msgpack", "--line", "{key} {value}"],
            capture_output=True,
            text=True,
            timeout=30,
            cwd="/",
        )
        assert out.returncode == 0, out.stderr
        lines = dict(line.split(" ", 1) for line in out.stdout.splitlines())
        assert json.loads(lines["rmae/toy/model"])["version"] == 2
        status = subprocess.run(
            [*base, "get", "-s", keys.status("toy", "holder"), "--decoder", "rmae"],
            capture_output=True,
            text=True,
            timeout=30,
            cwd="/",
        )
        got = json.loads(status.stdout.strip())
        assert got["schema"] == "rmae.Status" and got["value"]["msgs_out"] == 1
