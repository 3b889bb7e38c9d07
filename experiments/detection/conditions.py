"""The conditions a false-alarm run can add: a robot with hidden effects, and a CPU hog.

- **Hidden effects.** The robot of ``rmae demo --gateway ros2`` (``experiments.harness.emulated``):
  a ROS 2 driver emulated over rmw_zenoh, with joint friction and noisy sensors the system is
  never told of. The emulator has no repair, so such a run is intact only.
- **A CPU hog.** One busy process per core, for the whole run: the services then get their frames
  late and in bursts, as on a loaded computer.
"""

from __future__ import annotations

import os
import signal
import subprocess
import sys
from collections.abc import Iterator
from contextlib import contextmanager

HOG_CODE = "while True:\n    pass\n"


@contextmanager
def cpu_hog(n_procs: int | None = None) -> Iterator[list[int]]:
    """``n_procs`` busy processes (default: one per core) until the block ends; yields their
    ids."""
    n = n_procs if n_procs is not None else (os.cpu_count() or 1)
    if n < 1:
        raise ValueError(f"a CPU hog needs at least one process, got {n}")
    procs = [
        subprocess.Popen([sys.executable, "-c", HOG_CODE], stdin=subprocess.DEVNULL)
        for _ in range(n)
    ]
    try:
        yield [p.pid for p in procs]
    finally:
        for p in procs:  # each by its own id: nothing else is touched
            if p.poll() is None:
                p.send_signal(signal.SIGKILL)
            p.wait()
