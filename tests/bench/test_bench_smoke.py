"""The benchmark runs end to end with tiny counts, writes the documented keys, and its fast paths
compute the same thing as the naive baseline. No timing is asserted here."""

from __future__ import annotations

import json
import math
from pathlib import Path

import pytest
from typer.testing import CliRunner

from bench.core import FIGURES, Plan, make_setup
from bench.report import markdown
from cli.bench import app

FIGURE_KEYS = [*FIGURES, "twin_rtf"]
TINY = Plan(warmup=0, repeats=2, baseline_budget_s=0.0, train_epochs=1)
# max |fast − naive| in each figure's output unit (network units, rad, Mahalanobis d): float32
# noise is ~1e-5; l_ref [mm] of a few hundred mm comes through a z-search whose torque term is
# weighted by 1000, so its float32 noise reaches ~1e-2 mm
AGREE_TOL = {"controller_solve_ms": 0.05}


def test_cli_writes_every_key(tmp_path: Path) -> None:
    out = tmp_path / "bench.json"
    args = ["--out", str(out), "--robots", "elbow1", "--quick", "--repeats", "2", "--no-bus"]
    res = CliRunner().invoke(app, args)
    assert res.exit_code == 0, res.output
    doc = json.loads(out.read_text())
    figs = doc["robots"]["elbow1"]
    assert sorted(figs) == sorted(FIGURE_KEYS)
    for name, fig in figs.items():
        assert set(fig) == {"median", "p99", "baseline_median"}, name
        assert math.isfinite(fig["median"]) and fig["median"] > 0, name
        assert (fig["baseline_median"] is None) == (name == "twin_rtf"), name
    for key in ("bus_sensor_to_command_ms", "lockstep_rtf"):
        assert set(doc[key]) == {"median", "p99", "reason"}
        assert doc[key]["median"] is None and "no-bus" in doc[key]["reason"]
        assert doc["comparison"]["bus"][key]["met"] is None
    m = doc["machine"]
    assert m["cores_logical"] >= 1 and len(m["load_average_start"]) == 3
    assert m["versions"]["torch"] and m["versions"]["mujoco"]
    assert doc["weights"]["elbow1"]["weights_bytes"] == 4 * doc["weights"]["elbow1"]["n_weights"]
    assert len(doc["raw"]["robots"]["elbow1"]["inference_us"]["fast"]) == 20
    assert "inference" in res.output
    table = markdown(doc).splitlines()
    assert sum(line.startswith("| ") for line in table) == 1 + len(FIGURE_KEYS) + 2


def test_unknown_robot_is_refused(tmp_path: Path) -> None:
    res = CliRunner().invoke(app, ["--out", str(tmp_path / "b.json"), "--robots", "nope"])
    assert res.exit_code != 0
    assert "unknown robot" in res.output
    assert not (tmp_path / "b.json").exists()


@pytest.mark.parametrize("robot", ["elbow1", "arm5"])
def test_fast_paths_agree_with_the_naive_baseline(robot: str) -> None:
    s = make_setup(robot, seed=5, train_epochs=1)
    for name, (measure, _unit) in FIGURES.items():
        m = measure(s, TINY)
        tol = AGREE_TOL.get(name, 1e-3)
        assert m.agreement is not None and m.agreement <= tol, (name, m.agreement)
