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

Restarts follow each service's compose ``restart`` policy: an exit the launcher did not ask for
is restarted after a backoff (``restart_backoff_s``: 0.5 s doubling to 10 s; back to 0.5 s once a
service had run ``restart_reset_s``), each restart logged with the exit code. An exit that is not
restarted (``no``, or ``on-failure:N`` spent) is a failure: ``failed`` is set and ``check()``
raises. While stopping nothing restarts.

``secure=True`` runs the bus with identities: credentials are created at first start in
``credentials_dir`` (default ``bus.credentials.default_dir()``, outside the repository), the
router admits only those users and applies bus/access.py's policy, and a service's
``RMAE_ZENOH_CREDENTIALS`` (compose: ``/run/secrets/<target>``) is rewritten to its own file
there. ``tls`` puts the router on ``tls/localhost:<port>`` with that certificate.
"""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import threading
import time
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import IO, Any

from bus.credentials import (
    USERS_FILE,
    TlsFiles,
    credentials_file,
    default_dir,
    ensure_credentials,
)
from bus.router import free_tcp_endpoint
from launcher.compose import (
    ComposeError,
    RestartPolicy,
    ServiceDef,
    load,
    nice_for_shares,
    start_order,
)
from launcher.logs import LogSink
from launcher.procs import Proc, renice, signal_group, spawn, terminate

REPO = Path(__file__).resolve().parents[1]


def default_compose_file() -> Path:
    """``./compose.yaml`` if there is one, else the project's own."""
    here = Path.cwd() / "compose.yaml"
    return here if here.exists() else REPO / "compose.yaml"


ROUTER_NAME = "router"
CREDENTIALS_VAR = "RMAE_ZENOH_CREDENTIALS"
INSPECT_IDENTITY = "inspect"  # the launcher's own session: liveliness and statuses only


@dataclass
class ServiceRun:
    """One service's life under the launcher: its policy, restarts, last exit."""

    policy: RestartPolicy
    restarts: int = 0
    backoff_step: int = 0  # restarts since it last ran restart_reset_s
    started_at: float = 0.0
    last_exit: int | None = None
    next_start: float | None = None  # a restart is due at this time.monotonic()
    down: bool = False  # exited and will not be restarted
    stopped: bool = False  # stopped on purpose (Launcher.kill), until Launcher.restart

    @property
    def state(self) -> str:
        if self.stopped:
            return "stopped"
        if self.down:
            return "down"
        return "restarting" if self.next_start is not None else "running"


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
        secure: bool = False,
        credentials_dir: str | Path | None = None,
        tls: TlsFiles | None = None,
        restart_backoff_s: tuple[float, float] = (0.5, 10.0),
        restart_reset_s: float = 10.0,
    ) -> None:
        self.compose_file = Path(compose_file) if compose_file else default_compose_file()
        self.profiles = {profile} if isinstance(profile, str) else set(profile)
        self.lockstep = lockstep
        self.secure = secure
        self.credentials_dir = Path(credentials_dir) if credentials_dir else default_dir()
        self.tls = tls
        if endpoint is None:
            endpoint = free_tcp_endpoint()
            if tls is not None:  # the certificate names localhost
                endpoint = endpoint.replace("tcp/127.0.0.1:", "tls/localhost:")
        self.endpoint = endpoint
        self.restart_backoff_s = restart_backoff_s
        self.restart_reset_s = restart_reset_s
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
        self.runs = {s.name: ServiceRun(s.restart) for s in self.services}
        self._lock = threading.RLock()  # the watcher spawns (which takes it) while holding it
        self._failure: ServiceDiedError | None = None
        self.failed = threading.Event()
        self._stopping = False
        self._closed = threading.Event()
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
        env.pop(CREDENTIALS_VAR, None)
        identity = self.identity_of(service)
        if self.secure and identity is not None:
            env[CREDENTIALS_VAR] = str(credentials_file(self.credentials_dir, identity))
        if self.tls is not None and self.tls.root_ca is not None:
            env["RMAE_ZENOH_TLS_ROOT_CA"] = str(self.tls.root_ca)
        if self.lockstep:
            env["RMAE_LOCKSTEP"] = "true"
        env["PYTHONUNBUFFERED"] = "1"
        return env

    def identity_of(self, service: ServiceDef) -> str | None:
        """The bus identity compose gives a service: the secret its ``RMAE_ZENOH_CREDENTIALS``
        names (``/run/secrets/rmae_identity`` from the file ``gateway.json``: ``gateway``)."""
        mounted = service.environment.get(CREDENTIALS_VAR)
        name = service.secrets.get(mounted) if mounted else None
        return Path(name).stem if name else None

    def credentials_of(self, identity: str) -> Path:
        """The credentials file of ``identity`` (for processes the launcher does not start)."""
        return credentials_file(self.credentials_dir, identity)

    def client_settings(self, identity: str) -> dict[str, Any]:
        """``ServiceSettings`` fields that put a process of ``identity`` on this bus."""
        out: dict[str, Any] = {"zenoh_connect": [self.endpoint]}
        if self.secure:
            out["zenoh_credentials"] = self.credentials_of(identity)
        if self.tls is not None and self.tls.root_ca is not None:
            out["zenoh_tls_root_ca"] = self.tls.root_ca
        return out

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
    def _spawn(
        self, name: str, cmd: list[str], env: dict[str, str], die_with_parent: bool | None = None
    ) -> Proc:
        try:
            proc = spawn(name, cmd, env, self.cwd, self._sink.write, die_with_parent)
        except OSError as exc:
            raise ComposeError(f"cannot start {name}: {' '.join(cmd)}: {exc}") from exc
        with self._lock:
            self._procs[name] = proc
        if name in self.runs:
            self.runs[name].started_at = time.monotonic()
        return proc

    def _start_service(self, service: ServiceDef, die_with_parent: bool | None = None) -> Proc:
        proc = self._spawn(
            service.name, self.command_of(service), self.environment_of(service), die_with_parent
        )
        renice(proc, nice_for_shares(service.cpu_shares), self._sink.note)
        return proc

    def _start_router(self) -> None:
        cmd = [sys.executable, "-m", "bus.router", "--listen", self.endpoint]
        if self.secure:
            cmd += ["--users", str(self.credentials_dir / USERS_FILE)]
        else:
            self._sink.error(
                "INSECURE: the bus is open, anyone who reaches the router may read and command"
            )
        if self.tls is not None:
            cmd += ["--tls-cert", str(self.tls.certificate), "--tls-key", str(self.tls.private_key)]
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
            if self.secure:
                extra = [i for i in map(self.identity_of, self.services) if i is not None]
                ensure_credentials(self.credentials_dir, extra)
                for service in self.services:
                    if self.identity_of(service) is None:
                        self._sink.error(
                            f"{service.name} declares no credentials ({CREDENTIALS_VAR} naming "
                            "a secret): it cannot join the secured bus"
                        )
            self._start_router()
            for service in self.services:
                for volume in service.volumes.values():
                    self.volume_dir(volume).mkdir(parents=True, exist_ok=True)
                self._sink.note(
                    f"starting {service.name}: {' '.join(service.command)} "
                    f"(restart: {service.restart})"
                )
                self._start_service(service)
        except BaseException:
            self.stop()
            raise
        self._monitor = threading.Thread(target=self._watch, name="launcher-watch", daemon=True)
        self._monitor.start()
        return self

    def _watch(self) -> None:
        """Notices exits, restarts by policy. Lives until ``stop`` has ended every process: the
        services it restarts die with it (their death signal fires when this thread ends)."""
        while not self._closed.is_set():
            with self._lock:
                if not self._stopping:
                    self._watch_once()
            self._closed.wait(0.1)

    def _watch_once(self) -> None:
        now = time.monotonic()
        for proc in list(self._procs.values()):
            code = proc.popen.poll()
            if code is None or proc.expected_exit:
                continue
            proc.expected_exit = True  # handled once
            if proc.reader is not None:
                proc.reader.join(1.0)  # its last words first
            run = self.runs.get(proc.name)
            if run is None or not run.policy.restarts_after(code, run.restarts):
                self._died(proc, code, run)
                continue
            run.last_exit = code
            if now - run.started_at >= self.restart_reset_s:
                run.backoff_step = 0
            first, cap = self.restart_backoff_s
            delay = min(cap, first * 2**run.backoff_step)
            run.backoff_step += 1
            run.next_start = now + delay
            self._sink.error(
                f"service {proc.name} exited with code {code} after {now - run.started_at:.1f} s;"
                f" restart {run.restarts + 1} in {delay:g} s (restart: {run.policy})"
            )
        for service in self.services:
            run = self.runs[service.name]
            if run.next_start is not None and now >= run.next_start:
                run.next_start = None
                run.restarts += 1
                proc = self._start_service(service, die_with_parent=True)
                self._sink.note(
                    f"restarted {service.name} (restart {run.restarts}, pid {proc.popen.pid})"
                )

    def _died(self, proc: Proc, code: int, run: ServiceRun | None) -> None:
        err = ServiceDiedError(proc.name, code, list(proc.lines)[-15:])
        if run is not None:
            run.last_exit, run.down = code, True
            why = "restart: no" if run.policy.mode == "no" else f"{run.restarts} restarts spent"
            self._sink.error(f"{err} ({why}: it stays down)")
        else:
            self._sink.error(str(err))
        self._failure = self._failure or err
        self.failed.set()

    def stop(self) -> dict[str, int | None]:
        """Stop everything (bounded); returns each process's exit code (None if unkillable)."""
        with self._lock:
            self._stopping = True  # from here on nothing restarts
            for run in self.runs.values():
                run.next_start = None
            procs = list(self._procs.values())
        order = [p for p in reversed(procs) if p.name != ROUTER_NAME]
        router = self._procs.get(ROUTER_NAME)
        self._terminate(order)
        if router is not None:
            self._terminate([router])
        self._closed.set()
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

    def states(self) -> dict[str, ServiceRun]:
        """Each service's state (running, restarting, down), restarts and last exit code."""
        with self._lock:
            return {name: ServiceRun(**vars(run)) for name, run in self.runs.items()}

    def pid(self, name: str) -> int:
        return self._procs[name].popen.pid

    def logs(self, name: str) -> list[str]:
        """The last lines a process printed."""
        return list(self._procs[name].lines)

    def kill(self, name: str, sig: int = signal.SIGKILL, timeout_s: float = 5.0) -> int | None:
        """Deliberately stop one service (not reported as a failure)."""
        proc = self._procs[name]
        with self._lock:
            proc.expected_exit = True
            if name in self.runs:
                self.runs[name].stopped, self.runs[name].next_start = True, None
        signal_group(proc.popen, sig)
        try:
            return proc.popen.wait(timeout_s)
        except subprocess.TimeoutExpired:
            return None

    def restart(self, name: str) -> None:
        """Start a service (or the router) again after ``kill``, with the same command and
        environment; the router on the same endpoint, so the services reconnect to it."""
        old = self._procs.get(name)
        if old is not None and old.popen.poll() is None:
            raise RuntimeError(f"{name} is still running")
        if name == ROUTER_NAME:
            with self._lock:
                self._start_router()
            return
        service = next(s for s in self.services if s.name == name)
        with self._lock:
            run = self.runs[name]
            run.stopped = run.down = False
            run.next_start = None
            self._start_service(service)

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

    def session(self, identity: str = INSPECT_IDENTITY, **overrides: Any) -> Any:
        """A zenoh client session on the local router (the caller closes it); on a secured bus
        as ``identity`` (default: the read-only one)."""
        import zenoh

        from bus.zconfig import build_config

        settings = self.client_settings(identity)
        conf = build_config(
            connect=settings["zenoh_connect"],
            credentials=settings.get("zenoh_credentials", False),  # open bus: none
            tls_root_ca=settings.get("zenoh_tls_root_ca"),
            overrides=overrides or None,
        )
        return zenoh.open(conf)
