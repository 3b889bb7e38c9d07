"""The bus identities' passwords: generated once, kept outside the repository, files mode 0600.

    ensure_credentials(folder)        # <folder>/<identity>.json for every identity of the policy,
                                      # <folder>/users.txt, the router's user:password list, and
                                      # <folder>/inspect.json5, a zenoh config for the zenoh CLI
    read_credentials(path)            # Credentials(user, password), or a CredentialsError naming
                                      # the file and what is wrong with it

    python -m launcher.credentials [--dir DIR]   # for compose: the files its secrets name

The default folder is ``$RMAE_CREDENTIALS_DIR``, else ``$XDG_CONFIG_HOME/rmae/credentials``
(``~/.config/rmae/credentials``). Existing files are kept: a restart does not change passwords.
A credentials file that group or others may read is refused, as ssh refuses such a key.
"""

from __future__ import annotations

import json
import os
import secrets
import stat
from collections.abc import Iterable
from dataclasses import dataclass
from pathlib import Path

USERS_FILE = "users.txt"
READ_ONLY_IDENTITY = "inspect"  # bus.access.READ_ONLY
INSPECT_ZENOH_CONFIG = "inspect.json5"  # the read-only identity as a zenoh config (zenoh CLI)


class CredentialsError(ValueError):
    """A credentials file that is missing, unreadable, too open or malformed."""


@dataclass(frozen=True)
class Credentials:
    user: str
    password: str = ""

    def __repr__(self) -> str:  # never print a password into a log
        return f"Credentials(user={self.user!r})"


@dataclass(frozen=True)
class TlsFiles:
    """A router's TLS certificate and key (PEM); its clients trust ``root_ca``."""

    certificate: Path
    private_key: Path
    root_ca: Path | None = None


def default_dir() -> Path:
    env = os.environ.get("RMAE_CREDENTIALS_DIR")
    if env:
        return Path(env).expanduser()
    base = os.environ.get("XDG_CONFIG_HOME") or str(Path.home() / ".config")
    return Path(base) / "rmae" / "credentials"


def credentials_file(folder: str | Path, identity: str) -> Path:
    return Path(folder) / f"{identity}.json"


def read_credentials(path: str | Path) -> Credentials:
    """The user and password in ``path`` (JSON ``{"user": ..., "password": ...}``)."""
    path = Path(path)
    try:
        mode = path.stat().st_mode
        text = path.read_text()
    except FileNotFoundError:
        raise CredentialsError(
            f"credentials file {path}: does not exist (rmae up creates it at first start; "
            "for compose run `python -m launcher.credentials`)"
        ) from None
    except OSError as exc:
        raise CredentialsError(f"credentials file {path}: cannot be read: {exc}") from None
    if mode & (stat.S_IRWXG | stat.S_IRWXO):
        raise CredentialsError(
            f"credentials file {path}: group or others may read it (mode {stat.S_IMODE(mode):o});"
            f" run chmod 600 {path}"
        )
    try:
        data = json.loads(text)
        creds = Credentials(str(data["user"]), str(data["password"]))
    except (ValueError, KeyError, TypeError) as exc:
        raise CredentialsError(
            f'credentials file {path}: not JSON {{"user": ..., "password": ...}}: {exc!r}'
        ) from None
    if not creds.user or not creds.password or ":" in creds.user:
        raise CredentialsError(f"credentials file {path}: empty user or password, or ':' in user")
    return creds


def _write_private(path: Path, text: str) -> None:
    """Write ``text`` to ``path`` with mode 0600 from the first byte on."""
    tmp = path.with_name(path.name + ".tmp")
    fd = os.open(tmp, os.O_WRONLY | os.O_CREAT | os.O_TRUNC, 0o600)
    with os.fdopen(fd, "w") as f:
        f.write(text)
    os.replace(tmp, path)


def ensure_credentials(folder: str | Path | None = None, identities: Iterable[str] = ()) -> Path:
    """Create the missing identities' files (random passwords) and the router's users file."""
    from bus.access import POLICY  # every identity the router admits

    folder = Path(folder) if folder is not None else default_dir()
    folder.mkdir(parents=True, exist_ok=True, mode=0o700)
    os.chmod(folder, 0o700)
    lines = []
    for identity in sorted({*POLICY, *identities}):
        path = credentials_file(folder, identity)
        if not path.exists():
            creds = Credentials(identity, secrets.token_urlsafe(24))
            _write_private(path, json.dumps({"user": creds.user, "password": creds.password}))
        creds = read_credentials(path)
        if creds.user != identity:
            raise CredentialsError(f"credentials file {path}: user {creds.user!r}, not {identity}")
        lines.append(f"{creds.user}:{creds.password}\n")
    _write_private(folder / USERS_FILE, "".join(lines))
    inspect = read_credentials(credentials_file(folder, READ_ONLY_IDENTITY))
    _write_private(folder / INSPECT_ZENOH_CONFIG, _zenoh_client_config(inspect))
    return folder


def _zenoh_client_config(creds: Credentials) -> str:
    """A zenoh client config (JSON5) for tools that take one: ``zenoh --config FILE``."""
    conf = {
        "mode": "client",
        "scouting": {"multicast": {"enabled": False}, "gossip": {"enabled": False}},
        "transport": {"auth": {"usrpwd": {"user": creds.user, "password": creds.password}}},
    }
    return json.dumps(conf, indent=2) + "\n"
