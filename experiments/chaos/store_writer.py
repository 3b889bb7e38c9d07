"""A model-store that never stops writing, for the crash trials: ``python -m
experiments.chaos.store_writer ROOT TRIAL``.

It prints ``ready`` once, then, after each write the store has committed, ``latest <version>``
or ``snapshot <id>``: what a caller would have been acknowledged. Versions go on from what the
store holds, so every trial of a run writes on top of the last one's files.
"""

from __future__ import annotations

import sys

from rmae.model import RmaeModel
from schemas.messages import ModelUpdate
from services.model_store.core import ModelStoreCore
from services.model_store.store import ModelStore

ROBOT = "elbow1"


def model_update(version: int) -> ModelUpdate:
    """A real elbow1 model, as the learner publishes it, at ``version``."""
    model = RmaeModel.new(ROBOT, 1, 3, seed=version % 7)
    model.version = version
    blob = model.to_bytes()
    return ModelUpdate(
        version=version,
        t_ns=version * 1_000_000,
        robot=ROBOT,
        D=1,
        M=3,
        r=[1, 1, 1],
        origin="online",
        blob=blob,
        sha256=ModelUpdate.digest(blob),
    )


def main(root: str) -> None:
    core = ModelStoreCore.open(ModelStore(root, ROBOT))
    store = core.store
    version = core.model_version or 0
    updates = [model_update(version + k + 1) for k in range(3)]
    print("ready", flush=True)
    n = 0
    while True:
        version += 1
        update = updates[n % 3].model_copy(update={"version": version})
        store.save_latest(update)
        print(f"latest {version}", flush=True)
        if n % 2 == 0:
            info = store.snapshot(update, f"crash trial {n}", [1, 1, 1], update.t_ns)
            print(f"snapshot {info.snapshot_id}", flush=True)
        n += 1


if __name__ == "__main__":
    main(sys.argv[1])
