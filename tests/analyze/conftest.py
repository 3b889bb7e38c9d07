"""Fixtures of the analysis tests: one recorded live run (about 10 s) shared by the tests."""

from __future__ import annotations

from collections.abc import Iterator
from pathlib import Path

import pytest

from schemas import load_robot
from schemas.robot import RobotSpec
from tests.analyze.live_run import LiveRun, run_live

# the live detector's settings (not in the log: AnomalyReport carries the threshold only)
LIVE_DETECTOR = '{"min_samples": 5, "n_data": 5, "verify_timeout_s": 1.0}'


@pytest.fixture(scope="session")
def elbow1() -> RobotSpec:
    return load_robot("elbow1")


@pytest.fixture(scope="session")
def endpoint() -> Iterator[str]:
    from bus.router import free_tcp_endpoint, router

    ep = free_tcp_endpoint()
    with router([ep]):
        yield ep


@pytest.fixture(scope="session")
def live(tmp_path_factory: pytest.TempPathFactory, endpoint: str, elbow1: RobotSpec) -> LiveRun:
    out = tmp_path_factory.mktemp("live") / "live.mcap"
    return run_live(out, endpoint, elbow1)


@pytest.fixture(scope="session")
def recording_without_models(tmp_path_factory: pytest.TempPathFactory, live: LiveRun) -> Path:
    """The live run's sensor frames alone, as ``rmae sim run`` or a bare recorder leaves them."""
    from schemas import keys
    from schemas.recording import BusReader, BusRecorder

    out = tmp_path_factory.mktemp("bare") / "frames.mcap"
    with BusRecorder(out) as rec:
        for r in BusReader(live.recording).records(keys.sensors("elbow1")):
            rec.write(r.key, r.payload, r.encoding, r.t_ns)
    return out
