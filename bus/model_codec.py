"""Between ``rmae.model.RmaeModel`` and the bus's ``ModelUpdate``: the one place both meet.

Every service that receives the latched ``model`` key uses ``decode_model`` (through
``bus.shell.CoreService``), which refuses a model for another robot (name, D, M) or with a bad
checksum with ``ModelRejectedError``.
"""

from __future__ import annotations

from typing import Literal

from rmae.errors import RmaeError
from rmae.model import RmaeModel
from schemas.messages import ModelUpdate
from schemas.robot import RobotSpec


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
