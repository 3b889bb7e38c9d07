"""BLAS thread control: the RMAE matrices are tiny, and a multi-threaded BLAS on a busy machine
spends far more time handing work between threads than multiplying (measured: one training step
6.9 ms with numpy's default 2 OpenBLAS threads under load, 0.8 ms with 1).

``blas_threads(n)`` sets numpy's bundled OpenBLAS (and torch's intra-op pool) to ``n`` threads and
returns the previous count; ``single_threaded()`` does it for a ``with`` block.
"""

from __future__ import annotations

import ctypes
import glob
import os
from collections.abc import Iterator
from contextlib import contextmanager
from functools import lru_cache
from typing import Any

import numpy as np


@lru_cache(maxsize=1)
def _openblas() -> tuple[Any, Any] | None:
    libs = glob.glob(os.path.join(os.path.dirname(np.__file__) + ".libs", "*openblas*"))
    for path in libs:
        try:
            lib = ctypes.CDLL(path)
        except OSError:
            continue
        for prefix in ("scipy_openblas", "openblas"):
            for suffix in ("64_", ""):
                get = getattr(lib, f"{prefix}_get_num_threads{suffix}", None)
                put = getattr(lib, f"{prefix}_set_num_threads{suffix}", None)
                if get is not None and put is not None:
                    return get, put
    return None


def blas_threads(n: int) -> int:
    """Set numpy's BLAS and torch to ``n`` threads; returns the previous BLAS count (0: unknown)."""
    import torch

    torch.set_num_threads(n)
    fns = _openblas()
    if fns is None:
        return 0
    get, put = fns
    previous = int(get())
    put(int(n))
    return previous


@contextmanager
def single_threaded() -> Iterator[None]:
    import torch

    torch_prev = torch.get_num_threads()
    prev = blas_threads(1)
    try:
        yield
    finally:
        if prev:
            blas_threads(prev)
        torch.set_num_threads(torch_prev)
