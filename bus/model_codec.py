"""Between ``rmae.model.RmaeModel`` and the bus's ``ModelUpdate``: the one place both meet.

Every service that receives the latched ``model`` key uses ``decode_model``, which refuses a model
for another robot (name, D, M) or with a bad checksum with ``ModelRejectedError``.
"""

from __future__ import annotations

import logging
import time
from collections.abc import Callable
from typing import Any, Literal

from bus import RequestError
from rmae.errors import RmaeError
from rmae.model import RmaeModel
from schemas import keys
from schemas.messages import ModelUpdate, RuptureState
from schemas.robot import RobotSpec

log = logging.getLogger("services.models")

# how long a service waits for the gateway's latched spec at start: processes start together and
# the gateway (MuJoCo, torch imports) can take many seconds on a loaded machine
SPEC_WAIT_S = 60.0


class ModelRejectedError(ValueError):
    """A model update that does not fit this robot or does not parse."""


def encode_model(
    model: RmaeModel, t_ns: int, origin: Literal["initial", "online", "restored"]
) -> ModelUpdate:
    blob = model.to_bytes()
    return ModelUpdate(
        version=int(model.version),
        t_ns=int(t_ns),
        robot=model.robot,
        D=model.D,
        M=model.M,
        r=[int(x) for x in model.r],
        origin=origin,
        blob=blob,
        sha256=ModelUpdate.digest(blob),
    )


def decode_model(update: ModelUpdate, spec: RobotSpec) -> RmaeModel:
    try:
        model = RmaeModel.from_bytes(
            update.blob, expect_robot=spec.name, expect_dims=(spec.D, spec.M)
        )
    except RmaeError as exc:
        raise ModelRejectedError(f"model v{update.version}: {exc}") from None
    model.version = update.version  # the bus version is authoritative
    return model


def wait_spec(service: Any, timeout_s: float = SPEC_WAIT_S) -> RobotSpec:
    """``service.wait_for_spec`` retried until ``timeout_s``.

    The runtime's latched inbox signals a value before its handler has stored the spec, so one
    ``wait_for_spec`` call can return empty-handed a moment before the spec is there.
    """
    end = time.monotonic() + timeout_s
    while True:
        try:
            return service.wait_for_spec(min(1.0, max(0.01, end - time.monotonic())))  # type: ignore[no-any-return]
        except RequestError:
            if time.monotonic() >= end:
                raise
            time.sleep(0.02)


def follow(
    service: Any,
    on_model: Callable[[RmaeModel], object] | None,
    on_rupture: Callable[[RuptureState], object] | None,
) -> None:
    """Subscribe ``service`` (a ServiceBase) to the latched model and rupture keys.

    Models for another robot are counted as rejects (``model:mismatch``) and never used.
    """
    robot = service.robot

    def model_in(update: ModelUpdate) -> None:
        spec = wait_spec(service, 5.0)
        try:
            model = decode_model(update, spec)
        except ModelRejectedError as exc:
            service.counters.reject("model:mismatch")
            log.warning("%s: %s", service.name, exc)
            return
        assert on_model is not None
        on_model(model)

    if on_model is not None:
        service.subscribe_latched(keys.model(robot), ModelUpdate, model_in)
    if on_rupture is not None:
        service.subscribe_latched(keys.rupture(robot), RuptureState, on_rupture)
