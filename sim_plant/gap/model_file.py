"""model.json, as ``rmae gap find`` writes it: the nominal robot plus the identified effects.

``load_model`` gives what a twin needs to be built from it: ``SimPlant(spec, effects=effects)``.
"""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

from schemas.robot import RobotSpec
from sim_plant.effects import Effect, EffectError, make_effect
from sim_plant.gap.report import MODEL_KIND


class ModelFileError(ValueError):
    """A model file that is not a twin model or names a bad effect."""


def effects_from(entries: list[dict[str, Any]], spec: RobotSpec) -> list[Effect]:
    out = []
    for k, e in enumerate(entries):
        try:
            kw = dict(e.get("params", {}))
            if e.get("muscle") is not None:
                kw["muscle"] = e["muscle"]
            eff = make_effect(str(e["name"]), **kw)
            eff.check(spec)
        except (EffectError, KeyError, TypeError) as exc:
            raise ModelFileError(f"effects[{k}]: {exc}") from None
        out.append(eff)
    return out


def load_model(path: str | Path) -> tuple[RobotSpec, list[Effect]]:
    try:
        doc = json.loads(Path(path).read_text())
    except (OSError, ValueError) as exc:
        raise ModelFileError(f"{path}: {exc}") from None
    if not isinstance(doc, dict) or doc.get("kind") != MODEL_KIND:
        raise ModelFileError(f"{path}: not a twin model (kind must be {MODEL_KIND!r})")
    try:
        spec = RobotSpec.model_validate(doc["robot"])
    except (KeyError, ValueError) as exc:
        raise ModelFileError(f"{path}: robot: {str(exc).splitlines()[0]}") from None
    return spec, effects_from(list(doc.get("effects", [])), spec)
