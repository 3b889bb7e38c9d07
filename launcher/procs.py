"""Child processes of the launcher: spawn with a line pump, signal whole process groups, stop.

Each child leads its own session (so our signals, not the terminal's, decide the order of
shutdown) and, when spawned from the main thread or the launcher's watcher, gets SIGTERM should
the launcher die (Linux ``PR_SET_PDEATHSIG``): a killed launcher leaves no orphans.
"""

from __future__ import annotations

import contextlib
import ctypes
import os
import signal
import subprocess
import threading
import time
from collections import deque
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Any


class Proc:
    """A running child: its Popen, its last output lines, whether its exit is expected."""

    def __init__(self, name: str, popen: subprocess.Popen[str], tail: int = 40) -> None:
        self.name = name
        self.popen = popen
        self.lines: deque[str] = deque(maxlen=tail)
        self.expected_exit = False
        self.reader: threading.Thread | None = None

    def _pump(self, on_line: Callable[[str, str], None]) -> None:
        assert self.popen.stdout is not None
        for raw in self.popen.stdout:
            line = raw.rstrip("\n")
            self.lines.append(line)
            on_line(self.name, line)


def spawn(
    name: str,
    cmd: Sequence[str],
    env: dict[str, str],
    cwd: Path,
    on_line: Callable[[str, str], None],
    die_with_parent: bool | None = None,
) -> Proc:
    """Start ``cmd``; every output line (stdout and stderr) goes to ``on_line(name, line)``.

    ``die_with_parent``: arm the death signal (default: when called from the main thread). It
    fires when the calling thread ends, so only a thread that lives as long as the launcher (its
    main thread, its watcher) may ask for it."""
    if die_with_parent is None:
        die_with_parent = _on_main_thread()
    popen = subprocess.Popen(
        list(cmd),
        env=env,
        cwd=cwd,
        stdout=subprocess.PIPE,
        stderr=subprocess.STDOUT,
        stdin=subprocess.DEVNULL,
        text=True,
        bufsize=1,
        start_new_session=True,
        preexec_fn=_die_with_parent() if die_with_parent else None,
    )
    proc = Proc(name, popen)
    proc.reader = threading.Thread(target=proc._pump, args=(on_line,), daemon=True)
    proc.reader.start()
    return proc


def terminate(procs: Sequence[Proc], timeout_s: float, on_error: Callable[[str], None]) -> None:
    """SIGTERM each group, wait up to ``timeout_s`` in all, SIGKILL what is left."""
    for p in procs:
        p.expected_exit = True
        signal_group(p.popen, signal.SIGTERM)
    deadline = time.monotonic() + timeout_s
    for p in procs:
        try:
            p.popen.wait(max(0.0, deadline - time.monotonic()))
        except subprocess.TimeoutExpired:
            on_error(f"{p.name} ignored SIGTERM for {timeout_s:g} s: killing")
            signal_group(p.popen, signal.SIGKILL)
            try:
                p.popen.wait(2.0)
            except subprocess.TimeoutExpired:
                on_error(f"{p.name} (pid {p.popen.pid}) did not die")
    for p in procs:
        # leftovers of the group (helpers it forked) would hold its output open
        with contextlib.suppress(ProcessLookupError, PermissionError):
            os.killpg(p.popen.pid, signal.SIGKILL)
    reader_deadline = time.monotonic() + 1.0
    for p in procs:
        if p.reader is not None:
            p.reader.join(max(0.0, reader_deadline - time.monotonic()))


def renice(proc: Proc, nice: int, note: Callable[[str], None]) -> None:
    """Lower ``proc``'s CPU weight to ``nice`` (its threads included); a refusal is only noted."""
    if nice <= 0:
        return
    try:
        for tid in os.listdir(f"/proc/{proc.popen.pid}/task"):
            os.setpriority(os.PRIO_PROCESS, int(tid), nice)
    except OSError:
        try:  # no /proc (not Linux): the process alone; its threads inherit it from here on
            os.setpriority(os.PRIO_PROCESS, proc.popen.pid, nice)
        except OSError as exc:
            note(f"{proc.name}: cannot lower its priority to nice {nice}: {exc}")
            return
    note(f"{proc.name}: nice {nice} (cpu_shares)")


def signal_group(popen: subprocess.Popen[str], sig: int) -> None:
    if popen.poll() is not None:
        return
    with contextlib.suppress(ProcessLookupError, PermissionError):
        os.killpg(popen.pid, sig)


def _on_main_thread() -> bool:
    return threading.current_thread() is threading.main_thread()


def _die_with_parent() -> Any:
    """The death signal fires when the spawning *thread* ends: only used from the main thread,
    whose end is the process's."""
    try:
        libc = ctypes.CDLL("libc.so.6", use_errno=True)
    except OSError:
        return None

    def arm() -> None:
        libc.prctl(1, signal.SIGTERM)  # PR_SET_PDEATHSIG

    return arm
