"""Settings layering (defaults → file → env → overrides) and the zenoh config builder."""

from __future__ import annotations

import json

import pytest
from pydantic import ValidationError

from bus import ServiceSettings, SettingsError, ZenohConfigError, build_config
from bus.settings import service_config


class GainSettings(ServiceSettings):
    model_config = service_config("model-store")
    gain: float = 1.0
    tags: list[str] = []


def test_defaults_load(monkeypatch) -> None:
    for var in ("RMAE_ROBOT", "RMAE_ZENOH_CONNECT", "RMAE_MODEL_STORE_GAIN", "RMAE_CONFIG_FILE"):
        monkeypatch.delenv(var, raising=False)
    s = GainSettings.load()
    assert (s.robot, s.zenoh_mode, s.zenoh_connect, s.gain) == (
        "elbow1",
        "client",
        ["tcp/127.0.0.1:7447"],
        1.0,
    )


def test_layers_file_then_env_then_overrides(monkeypatch, tmp_path) -> None:
    cfg = tmp_path / "c.yaml"
    cfg.write_text("gain: 4.0\nrobot: from_file\nlog_level: DEBUG\ntags: [a, b]\n")
    monkeypatch.setenv("RMAE_ROBOT", "arm5")
    monkeypatch.setenv("RMAE_MODEL_STORE_GAIN", "2.5")
    monkeypatch.setenv("RMAE_ZENOH_CONNECT", "tcp/10.0.0.1:7447, tcp/10.0.0.2:7447")
    monkeypatch.setenv("RMAE_LOCKSTEP", "true")
    s = GainSettings.load(cfg)
    assert (s.robot, s.gain, s.log_level, s.tags, s.lockstep) == (
        "arm5",
        2.5,
        "DEBUG",
        ["a", "b"],
        True,
    )
    assert s.zenoh_connect == ["tcp/10.0.0.1:7447", "tcp/10.0.0.2:7447"]
    assert GainSettings.load(cfg, gain=9.0, robot="x").gain == 9.0
    monkeypatch.setenv("RMAE_MODEL_STORE_CONFIG_FILE", str(cfg))
    monkeypatch.delenv("RMAE_MODEL_STORE_GAIN")
    assert GainSettings.load().gain == 4.0


def test_bad_inputs_are_named(monkeypatch, tmp_path) -> None:
    with pytest.raises(ValidationError, match="bogus"):
        GainSettings.load(bogus=1)
    monkeypatch.setenv("RMAE_MODEL_STORE_GAIN", "fast")
    with pytest.raises(ValidationError, match="gain"):
        GainSettings.load()
    monkeypatch.delenv("RMAE_MODEL_STORE_GAIN")
    bad = tmp_path / "bad.json"
    bad.write_text("[1, 2]")
    with pytest.raises(SettingsError, match="mapping"):
        GainSettings.load(bad)
    with pytest.raises(SettingsError, match="missing"):
        GainSettings.load(tmp_path / "missing.yaml")


def test_zenoh_config_layers(tmp_path) -> None:
    conf = build_config(connect=["tcp/127.0.0.1:9"], overrides={"transport/link/tx/lease": 5000})
    assert json.loads(conf.get_json("transport/link/tx/lease")) == 5000
    assert json.loads(conf.get_json("connect/endpoints")) == ["tcp/127.0.0.1:9"]
    router = build_config(mode="router", listen=["tcp/127.0.0.1:9"])
    assert json.loads(router.get_json("scouting/delay")) == 0
    f = tmp_path / "z.json5"
    f.write_text('{ mode: "peer", scouting: { multicast: { enabled: false } } }')
    from_file = build_config(config_file=f, connect=["tcp/127.0.0.1:9"])
    assert json.loads(from_file.get_json("mode")) == "peer"
    with pytest.raises(ZenohConfigError, match="nope"):
        build_config(overrides={"nope/x": 1})
    with pytest.raises(ZenohConfigError):
        build_config(config_file=tmp_path / "absent.json5")
