"""Runs compose.yaml's services as local processes around a Python zenoh router.

    with Launcher(profile="sim", lockstep=True) as up:
        session = up.session()            # a client of the local router
        ...
        up.check()                        # raises ServiceDiedError if a service exited

Each service gets the environment compose declares (interpolated from ours), with the router
endpoint rewritten to the local router, ``RMAE_LOCKSTEP`` set by ``lockstep`` and ``python``
replaced by this interpreter. Output lines are prefixed ``name |`` (coloured on a terminal).
Named volumes become folders under ``state_dir/volumes/<name>`` (default: ``runs/launcher`` next
to compose.yaml), and environment values that name a path inside a volume's mount point are
rewritten to that folder. Stopping sends SIGTERM to every process group (services first, in
reverse start order, then the router), waits ``stop_timeout_s`` and kills what is left.
"""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import threading
import time
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import IO, Any

from bus.router import free_tcp_endpoint
from launcher.compose import ComposeError, ServiceDef, load, nice_for_shares, start_order
from launcher.logs import LogSink
from launcher.procs import Proc, renice, signal_group, spawn, terminate

REPO = Path(__file__).resolve().parents[1]


def default_compose_file() -> Path:
    """``./compose.yaml`` if there is one, else the project's own."""
    here = Path.cwd() / "compose.yaml"
    return here if here.exists() else REPO / "compose.yaml"


ROUTER_NAME = "router"


class ServiceDiedError(RuntimeError):
    """A launched process exited while the system was meant to be running."""

    def __init__(self, name: str, returncode: int, tail: Sequence[str]) -> None:
        lines = "\n".join(f"  {line}" for line in tail) or "  (no output)"
        super().__init__(f"service {name} exited with code {returncode}; its last lines:\n{lines}")
        self.name = name
        self.returncode = returncode
        self.tail = list(tail)


class Launcher:
    """Starts the router and the services of one compose profile; a context manager."""

    def __init__(
        self,
        compose_file: str | Path | None = None,
        *,
        profile: str | Sequence[str] = "sim",
        lockstep: bool = False,
        robot: str | None = None,
        services: Sequence[str] | None = None,
        env: Mapping[str, str] | None = None,
        endpoint: str | None = None,
        stop_timeout_s: float = 5.0,
        ready_timeout_s: float = 15.0,
        log: IO[str] | None = None,
        color: bool | None = None,
        cwd: str | Path | None = None,
        state_dir: str | Path | None = None,
    ) -> None:
        self.compose_file = Path(compose_file) if compose_file else default_compose_file()
        self.profiles = {profile} if isinstance(profile, str) else set(profile)
        self.lockstep = lockstep
        self.endpoint = endpoint or free_tcp_endpoint()
        self.stop_timeout_s = stop_timeout_s
        self.ready_timeout_s = ready_timeout_s
        self.cwd = Path(cwd) if cwd is not None else self.compose_file.parent
        default_state = self.compose_file.parent / "runs" / "launcher"
        self.state_dir = Path(state_dir) if state_dir is not None else default_state
        self._base_env = {**os.environ, **(env or {})}
        if robot is not None:
            self._base_env["RMAE_ROBOT"] = robot
        if lockstep:
            self._base_env["RMAE_LOCKSTEP"] = "true"
        self.services = self._select(services)
        self._sink = LogSink(log or sys.stdout, color)
        self._procs: dict[str, Proc] = {}
        self._lock = threading.Lock()
        self._failure: ServiceDiedError | None = None
        self.failed = threading.Event()
        self._stopping = False
        self._monitor: threading.Thread | None = None

    # ------------------------------------------------------------------ plan
    def _select(self, names: Sequence[str] | None) -> list[ServiceDef]:
        declared = load(self.compose_file, self._base_env)
        runnable = [s for s in declared if not s.is_router and s.active(self.profiles)]
        if names is not None:  # as with compose, naming a service runs it whatever its profile
            known = {s.name for s in declared}
            unknown = sorted(set(names) - known)
            if unknown:
                raise ComposeError(f"unknown services {unknown}; compose declares {sorted(known)}")
            runnable = [s for s in declared if s.name in set(names) and not s.is_router]
        for s in runnable:
            if not s.command:
                raise ComposeError(f"service {s.name} has no command to run locally")
        return start_order(runnable)

    def environment_of(self, service: ServiceDef) -> dict[str, str]:
        """What a service process gets: our env, compose's, then the local router endpoint."""
        env = {**self._base_env, **service.environment}
        for key, value in service.environment.items():
            env[key] = self._local_path(service, value)
        env["RMAE_ZENOH_CONNECT"] = self.endpoint
        env["RMAE_ZENOH_MODE"] = "client"
        if self.lockstep:
            env["RMAE_LOCKSTEP"] = "true"
        env["PYTHONUNBUFFERED"] = "1"
        return env

    def volume_dir(self, volume: str) -> Path:
        return self.state_dir / "volumes" / volume

    def _local_path(self, service: ServiceDef, value: str) -> str:
        for target, volume in service.volumes.items():
            if value == target or value.startswith(target + "/"):
                return str(self.volume_dir(volume)) + value[len(target) :]
        return value

    def command_of(self, service: ServiceDef) -> list[str]:
        cmd = list(service.command)
        if cmd and cmd[0] in ("python", "python3"):
            cmd[0] = sys.executable
        return cmd

    # ------------------------------------------------------------------ lifecycle
    def _spawn(self, name: str, cmd: list[str], env: dict[str, str]) -> Proc:
        try:
            proc = spawn(name, cmd, env, self.cwd, self._sink.write)
        except OSError as exc:
            raise ComposeError(f"cannot start {name}: {' '.join(cmd)}: {exc}") from exc
        with self._lock:
            self._procs[name] = proc
        return proc

    def _start_router(self) -> None:
        cmd = [sys.executable, "-m", "bus.router", "--listen", self.endpoint]
        proc = self._spawn(ROUTER_NAME, cmd, {**self._base_env, "PYTHONUNBUFFERED": "1"})
        deadline = time.monotonic() + self.ready_timeout_s
        while time.monotonic() < deadline:
            if any(line.startswith("ready ") for line in list(proc.lines)):
                return
            if proc.popen.poll() is not None:
                break
            time.sleep(0.02)
        code = proc.popen.poll()
        raise ServiceDiedError(ROUTER_NAME, -1 if code is None else code, list(proc.lines))

    def start(self) -> Launcher:
        """Router first, then the services in dependency order."""
        try:
            self._start_router()
            for service in self.services:
                for volume in service.volumes.values():
                    self.volume_dir(volume).mkdir(parents=True, exist_ok=True)
                self._sink.note(f"starting {service.name}: {' '.join(service.command)}")
                proc = self._spawn(
                    service.name, self.command_of(service), self.environment_of(service)
                )
                renice(proc, nice_for_shares(service.cpu_shares), self._sink.note)
        except BaseException:
            self.stop()
            raise
        self._monitor = threading.Thread(target=self._watch, name="launcher-watch", daemon=True)
        self._monitor.start()
        return self

    def _watch(self) -> None:
        while not self._stopping:
            for proc in list(self._procs.values()):
                code = proc.popen.poll()
                if code is not None and not proc.expected_exit and not self._stopping:
                    proc.expected_exit = True  # report once
                    if proc.reader is not None:
                        proc.reader.join(1.0)  # its last words first
                    err = ServiceDiedError(proc.name, code, list(proc.lines)[-15:])
                    self._failure = self._failure or err
                    self._sink.error(str(err))
                    self.failed.set()
            time.sleep(0.1)

    def stop(self) -> dict[str, int | None]:
        """Stop everything (bounded); returns each process's exit code (None if unkillable)."""
        self._stopping = True
        order = [p for p in reversed(list(self._procs.values())) if p.name != ROUTER_NAME]
        router = self._procs.get(ROUTER_NAME)
        self._terminate(order)
        if router is not None:
            self._terminate([router])
        if self._monitor is not None:
            self._monitor.join(1.0)
        return {name: p.popen.poll() for name, p in self._procs.items()}

    def _terminate(self, procs: list[Proc]) -> None:
        terminate(procs, self.stop_timeout_s, self._sink.error)

    def __enter__(self) -> Launcher:
        return self.start()

    def __exit__(self, *exc: object) -> None:
        self.stop()

    # ------------------------------------------------------------------ while running
    def check(self) -> None:
        """Raise the first ``ServiceDiedError`` seen, if any."""
        if self._failure is not None:
            raise self._failure

    def wait(self, timeout_s: float | None = None) -> bool:
        """Block until a service dies (True) or ``timeout_s`` passes (False)."""
        return self.failed.wait(timeout_s)

    def running(self) -> dict[str, bool]:
        return {name: p.popen.poll() is None for name, p in self._procs.items()}

    def pid(self, name: str) -> int:
        return self._procs[name].popen.pid

    def logs(self, name: str) -> list[str]:
        """The last lines a process printed."""
        return list(self._procs[name].lines)

    def kill(self, name: str, sig: int = signal.SIGKILL, timeout_s: float = 5.0) -> int | None:
        """Deliberately stop one service (not reported as a failure)."""
        proc = self._procs[name]
        proc.expected_exit = True
        signal_group(proc.popen, sig)
        try:
            return proc.popen.wait(timeout_s)
        except subprocess.TimeoutExpired:
            return None

    def restart(self, name: str) -> None:
        """Start a service again (after ``kill``), with the same command and environment."""
        service = next(s for s in self.services if s.name == name)
        old = self._procs.get(name)
        if old is not None and old.popen.poll() is None:
            raise RuntimeError(f"{name} is still running")
        self._spawn(name, self.command_of(service), self.environment_of(service))

    def wait_alive(
        self, services: Sequence[str], robot: str | None = None, timeout_s: float = 30.0
    ) -> set[str]:
        """Wait until these bus services (``ServiceBase.name``) hold their liveliness tokens;
        returns the ones still missing at the deadline (raises if a process died meanwhile)."""
        from schemas import keys

        robot = robot or self._robot()
        missing = set(services)
        deadline = time.monotonic() + timeout_s
        with self.session() as session:
            while missing and time.monotonic() < deadline:
                self.check()
                replies = session.liveliness().get(keys.alive_all(robot), timeout=1.0)
                alive = {str(r.ok.key_expr).rsplit("/", 1)[-1] for r in replies if r.ok}
                missing -= alive
                if missing:
                    time.sleep(0.1)
        return missing

    @property
    def robot(self) -> str:
        """The robot the services run for (their ``RMAE_ROBOT``)."""
        return self._robot()

    def _robot(self) -> str:
        for service in self.services:
            robot = self.environment_of(service).get("RMAE_ROBOT")
            if robot:
                return robot
        return self._base_env.get("RMAE_ROBOT", "elbow1")

    def session(self, **overrides: Any) -> Any:
        """A zenoh client session on the local router (the caller closes it)."""
        import zenoh

        from bus.zconfig import build_config

        return zenoh.open(build_config(connect=[self.endpoint], overrides=overrides or None))
