"""Author the shipped robot descriptions (elbow1.json, arm5.json) into schemas/robots/.

    .venv/bin/python scripts/robots/build.py [--out DIR]

Run it after editing ``parts.py``, ``elbow1.py`` or ``arm5.py``. The geometry is written in those
files by hand; only each muscle's ``length_origin_mm`` is computed, by
``sim_plant.calibration.calibrate``: the wrapped route length at the nominal posture minus the
elastic stretch at f_bias, so that every encoder reads l ≈ 0 mm there.
"""

from __future__ import annotations

import argparse
from pathlib import Path

from arm5 import arm5
from elbow1 import elbow1

from sim_plant.calibration import calibrate

SHIPPED = Path(__file__).resolve().parents[2] / "schemas" / "robots"


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--out", type=Path, default=SHIPPED, help="folder to write the JSON to")
    args = parser.parse_args(argv)
    args.out.mkdir(parents=True, exist_ok=True)
    for make in (elbow1, arm5):
        spec = calibrate(make())
        path = args.out / f"{spec.name}.json"
        path.write_text(spec.model_dump_json(indent=1) + "\n")
        print(f"wrote {path}")


if __name__ == "__main__":
    main()
