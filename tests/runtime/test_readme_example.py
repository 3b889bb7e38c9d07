"""bus/README.md's example service runs as written: a core fed by the bus, its answer published,
stale model versions ignored by the one guard."""

from __future__ import annotations

import re
import sys
import types
from pathlib import Path
from typing import Any

from schemas import keys
from schemas.messages import Estimate
from schemas.robots import load_robot
from tests.system.busutil import (
    Collector,
    bus,
    frame,
    model_update,
    put_until,
    running,
    serve_spec,
    wait,
)

README = Path(__file__).resolve().parents[2] / "bus" / "README.md"


def _example() -> dict[str, Any]:
    code = re.search(r"```python\n(.*?)```", README.read_text(), re.S)
    assert code is not None, "bus/README.md has no python example"
    module = types.ModuleType("bus_readme_example")
    sys.modules[module.__name__] = module  # dataclasses look their module up there
    exec(compile(code.group(1), str(README), "exec"), module.__dict__)  # noqa: S102 - our doc
    return module.__dict__


def test_the_readme_service_answers_frames_and_follows_the_model() -> None:
    ex = _example()
    spec = load_robot("elbow1")
    with bus() as (ep, session):
        serve_spec(session, spec)
        svc = ex["EchoService"](ex["EchoSettings"](robot="elbow1", zenoh_connect=[ep]))
        with running(svc):
            got = Collector(session, keys.estimate("elbow1"), Estimate)
            assert put_until(session, keys.sensors("elbow1"), frame(spec, 5), lambda: got.got)
            assert got.got[0].answers_seq == 5
            assert put_until(
                session, keys.model("elbow1"), model_update(spec, 3), lambda: svc.versions()[0]
            )
            assert svc.versions() == (3, None) and svc.core.model.version == 3
            put_until(session, keys.model("elbow1"), model_update(spec, 2), lambda: False, 1.0)
            assert wait(lambda: svc.core.ignored["stale_model"] > 0)
            assert svc.status().model_version == 3  # an older version never replaces a newer
