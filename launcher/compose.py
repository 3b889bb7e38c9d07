"""Reads compose.yaml the way ``docker compose`` does, as far as running local processes needs.

It resolves variable interpolation (``${VAR}``, ``${VAR:-default}``, ``${VAR-default}``,
``${VAR:?message}``, ``$$``), YAML merge keys, both environment forms (mapping or ``KEY=VALUE``
list), string or list commands, profiles, ``depends_on`` order, ``restart`` policies and the
secrets a service mounts (file secrets: where compose mounts them, ``/run/secrets/<target>``, and
the file's name). The router service (image ``eclipse/zenoh``) is reported separately: the
launcher replaces it with a Python router.
"""

from __future__ import annotations

import math
import re
import shlex
from collections.abc import Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import yaml

ROUTER_IMAGE = "eclipse/zenoh"
_VAR = re.compile(r"\$(?:\$|\{(?P<braced>[^}]*)\}|(?P<plain>[A-Za-z_][A-Za-z0-9_]*))")


class ComposeError(ValueError):
    """compose.yaml cannot be run as declared (missing variable, unknown service, cycle, ...)."""


SECRETS_DIR = "/run/secrets"
RESTART_MODES = ("no", "always", "on-failure", "unless-stopped")


@dataclass(frozen=True)
class RestartPolicy:
    """compose's ``restart``: ``no``, ``always``, ``on-failure[:N]``, ``unless-stopped``.

    Without ``docker stop`` or a daemon restart, ``always`` and ``unless-stopped`` are the same
    for the launcher: every exit it did not ask for is restarted."""

    mode: str = "no"
    max_retries: int | None = None  # on-failure:N: N restarts at most

    def restarts_after(self, code: int, restarts: int) -> bool:
        """Whether an exit with ``code`` (negative: killed by that signal) after ``restarts``
        earlier restarts is restarted."""
        if self.mode == "no":
            return False
        if self.mode == "on-failure":
            return code != 0 and (self.max_retries is None or restarts < self.max_retries)
        return True

    def __str__(self) -> str:
        return self.mode if self.max_retries is None else f"{self.mode}:{self.max_retries}"


def parse_restart(raw: Any, where: str) -> RestartPolicy:
    if raw is None or raw is False:  # YAML reads an unquoted `no` as false
        return RestartPolicy()
    mode, sep, count = str(raw).strip().partition(":")
    if mode not in RESTART_MODES or (sep and mode != "on-failure"):
        raise ComposeError(
            f"{where}: restart must be one of no, always, on-failure[:N], unless-stopped; "
            f"got {raw!r}"
        )
    if not sep:
        return RestartPolicy(mode)
    try:
        retries = int(count)
    except ValueError:
        retries = -1
    if retries < 0:
        raise ComposeError(f"{where}: on-failure:N needs a whole number N >= 0, got {raw!r}")
    return RestartPolicy(mode, retries)


@dataclass(frozen=True)
class ServiceDef:
    """One service of compose.yaml, resolved."""

    name: str
    command: list[str]
    environment: dict[str, str]
    profiles: list[str] = field(default_factory=list)
    depends_on: list[str] = field(default_factory=list)
    image: str = ""
    volumes: dict[str, str] = field(default_factory=dict, repr=False)  # target -> named volume
    cpu_shares: int | None = None  # CFS weight relative to 1024 (docker's cpu_shares)
    restart: RestartPolicy = field(default_factory=RestartPolicy)
    # mount path (/run/secrets/<target>) -> the secret's file name (its `file:` basename)
    secrets: dict[str, str] = field(default_factory=dict, repr=False)

    @property
    def is_router(self) -> bool:
        return self.image.split(":", 1)[0] == ROUTER_IMAGE

    def active(self, profiles: set[str]) -> bool:
        """Compose semantics: no profiles means always; else one of them must be enabled."""
        return not self.profiles or bool(profiles & set(self.profiles))


def interpolate(text: str, env: Mapping[str, str], where: str = "") -> str:
    """Substitute ``$VAR`` / ``${VAR...}`` in ``text`` from ``env``."""

    def sub(match: re.Match[str]) -> str:
        if match.group(0) == "$$":
            return "$"
        expr = match.group("braced") if match.group("braced") is not None else match.group("plain")
        for op in (":-", ":?", "-", "?", ":+", "+"):
            name, sep, arg = expr.partition(op)
            if sep and re.fullmatch(r"[A-Za-z_][A-Za-z0-9_]*", name):
                value = env.get(name)
                if op == ":-":
                    return value if value else arg
                if op == "-":
                    return value if value is not None else arg
                if op in (":?", "?") and (value is None or (op == ":?" and not value)):
                    raise ComposeError(f"{where}: variable {name} is required: {arg}")
                if op == ":+":
                    return arg if value else ""
                if op == "+":
                    return arg if value is not None else ""
                return value or ""
        if not re.fullmatch(r"[A-Za-z_][A-Za-z0-9_]*", expr):
            raise ComposeError(f"{where}: invalid interpolation ${{{expr}}}")
        return env.get(expr, "")

    return _VAR.sub(sub, text)


def _resolve(value: Any, env: Mapping[str, str], where: str) -> Any:
    if isinstance(value, str):
        return interpolate(value, env, where)
    if isinstance(value, list):
        return [_resolve(v, env, where) for v in value]
    if isinstance(value, dict):
        return {k: _resolve(v, env, f"{where}.{k}") for k, v in value.items()}
    return value


def _environment(raw: Any, where: str) -> dict[str, str]:
    if raw is None:
        return {}
    if isinstance(raw, dict):
        return {str(k): "" if v is None else _scalar(v) for k, v in raw.items()}
    if isinstance(raw, list):
        out: dict[str, str] = {}
        for item in raw:
            key, _, value = str(item).partition("=")
            out[key] = value
        return out
    raise ComposeError(f"{where}: environment must be a mapping or a list")


def _scalar(v: Any) -> str:
    if isinstance(v, bool):
        return "true" if v else "false"
    return str(v)


def _command(raw: Any, where: str) -> list[str]:
    if raw is None:
        return []
    if isinstance(raw, str):
        return shlex.split(raw)
    if isinstance(raw, list):
        return [str(c) for c in raw]
    raise ComposeError(f"{where}: command must be a string or a list")


def _depends(raw: Any) -> list[str]:
    if raw is None:
        return []
    return list(raw) if isinstance(raw, list | dict) else [str(raw)]


def _named_volumes(raw: Any) -> dict[str, str]:
    """Mount target → volume name, for named volumes only (bind mounts stay container-side)."""
    out: dict[str, str] = {}
    for item in raw or []:
        if isinstance(item, dict):
            source, target = item.get("source"), item.get("target")
            if item.get("type", "volume") != "volume" or not source or not target:
                continue
        else:
            source, _, rest = str(item).partition(":")
            target = rest.split(":", 1)[0]
        if source and target and not source.startswith((".", "/", "~")):
            out[str(target).rstrip("/")] = str(source)
    return out


def _secret_files(raw: Any, env: Mapping[str, str], where: str) -> dict[str, str]:
    """Top-level ``secrets``: name -> the file's name (file secrets only)."""
    out: dict[str, str] = {}
    for name, spec in (raw or {}).items():
        if isinstance(spec, dict) and spec.get("file"):
            out[str(name)] = Path(interpolate(str(spec["file"]), env, where)).name
    return out


def _service_secrets(raw: Any, files: Mapping[str, str], where: str) -> dict[str, str]:
    """A service's ``secrets`` (short or long syntax): mount path -> the secret's file name."""
    out: dict[str, str] = {}
    for item in raw or []:
        source, target = (
            (item.get("source"), item.get("target")) if isinstance(item, dict) else (item, None)
        )
        if not source:
            raise ComposeError(f"{where}: a secret without a source")
        if str(source) not in files:
            raise ComposeError(f"{where}: secret {source!r} is not a file secret of the file")
        target = str(target or source)
        path = target if target.startswith("/") else f"{SECRETS_DIR}/{target}"
        out[path] = files[str(source)]
    return out


def _cpu_shares(raw: Any, where: str) -> int | None:
    if raw is None:
        return None
    try:
        shares = int(str(raw))
    except ValueError:
        raise ComposeError(f"{where}: cpu_shares must be an integer, got {raw!r}") from None
    if shares < 2:
        raise ComposeError(f"{where}: cpu_shares must be at least 2, got {shares}")
    return shares


def nice_for_shares(shares: int | None) -> int:
    """The nice value giving a process the CFS weight ``shares`` / 1024 (1.25x per step).

    cgroup cpu shares and nice values are the same kernel weight: docker applies cpu_shares to
    the container's group, the launcher, running services as plain processes, applies the
    matching nice value (0 to 19: a weight above the default would need privileges).
    """
    if shares is None or shares >= 1024:
        return 0
    return min(19, round(math.log(1024 / shares) / math.log(1.25)))


def load(path: str | Path, env: Mapping[str, str]) -> list[ServiceDef]:
    """Every service of ``path`` in declaration order, interpolated with ``env``."""
    path = Path(path)
    try:
        doc = yaml.safe_load(path.read_text())
    except (OSError, yaml.YAMLError) as exc:
        raise ComposeError(f"{path}: {exc}") from exc
    if not isinstance(doc, dict) or not isinstance(doc.get("services"), dict):
        raise ComposeError(f"{path}: no services")
    secret_files = _secret_files(doc.get("secrets"), env, f"{path.name}: secrets")
    out = []
    for name, raw in doc["services"].items():
        where = f"{path.name}: services.{name}"
        svc = _resolve(raw or {}, env, where)
        out.append(
            ServiceDef(
                name=name,
                command=_command(svc.get("command"), where),
                environment=_environment(svc.get("environment"), where),
                profiles=[str(p) for p in svc.get("profiles", [])],
                depends_on=_depends(svc.get("depends_on")),
                image=str(svc.get("image", "")),
                volumes=_named_volumes(svc.get("volumes")),
                cpu_shares=_cpu_shares(svc.get("cpu_shares"), where),
                restart=parse_restart(svc.get("restart"), where),
                secrets=_service_secrets(svc.get("secrets"), secret_files, where),
            )
        )
    return out


def start_order(services: list[ServiceDef]) -> list[ServiceDef]:
    """Dependencies first, otherwise declaration order; dependencies outside the set are
    ignored (the router is started separately)."""
    by_name = {s.name: s for s in services}
    done: list[ServiceDef] = []
    seen: set[str] = set()

    def visit(s: ServiceDef, stack: tuple[str, ...]) -> None:
        if s.name in seen:
            return
        if s.name in stack:
            raise ComposeError(f"dependency cycle: {' -> '.join((*stack, s.name))}")
        for dep in s.depends_on:
            if dep in by_name:
                visit(by_name[dep], (*stack, s.name))
        seen.add(s.name)
        done.append(s)

    for s in services:
        visit(s, ())
    return done
