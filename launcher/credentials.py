"""``python -m launcher.credentials [--dir DIR]``: create the bus identities' files for compose.

compose.yaml's secrets name these files (``$RMAE_CREDENTIALS_DIR``, default
``~/.config/rmae/credentials``); ``rmae up`` creates them itself at first start. Existing files
are kept.
"""

from __future__ import annotations

import argparse
import sys
from collections.abc import Sequence
from pathlib import Path

from bus.access import POLICY
from bus.credentials import CredentialsError, default_dir, ensure_credentials


def main(argv: Sequence[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="python -m launcher.credentials", description=__doc__)
    parser.add_argument("--dir", type=Path, default=None, help=f"default {default_dir()}")
    args = parser.parse_args(argv)
    try:
        folder = ensure_credentials(args.dir)
    except (OSError, CredentialsError) as exc:
        print(f"launcher.credentials: {exc}", file=sys.stderr)
        return 1
    print(f"credentials in {folder} (identities: {', '.join(sorted(POLICY))})")
    return 0


if __name__ == "__main__":
    sys.exit(main())
