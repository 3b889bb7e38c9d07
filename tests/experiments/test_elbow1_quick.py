"""The --quick variant of ``rmae experiment elbow1``: one seed, short runs, real twin and training.

Checks the file structure and the orderings that a 60 s learning run already shows.
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from experiments.elbow1 import CELLS, Config
from experiments.run import run_elbow1
from rmae import blas_threads


@pytest.fixture(scope="module")
def results(tmp_path_factory: pytest.TempPathFactory) -> tuple[Path, dict]:
    blas_threads(1)
    out = tmp_path_factory.mktemp("elbow1")
    run_elbow1(out, Config.quick(), seeds=1, jobs=1)
    return out, json.loads((out / "results.json").read_text())


@pytest.mark.slow
@pytest.mark.timeout(900)
def test_files_and_structure(results: tuple[Path, dict]) -> None:
    out, res = results
    for name in ("results.json", "report.md", "learning_curve.png", "control_errors.png"):
        assert (out / name).stat().st_size > 0
    assert set(res["estimator"]) == set(CELLS) and set(res["controller"]) == set(CELLS)
    assert set(res["estimator"]["rupture_before_ol"]) == {"plain", "A", "A_prime"}
    assert set(res["estimator"]["no_rupture_after_ol"]) == {"plain"}
    assert set(res["controller"]["rupture_after_ol_with_r"]) == {"without_r", "with_r"}
    cell = res["controller"]["no_rupture_before_ol"]["without_r"]
    assert set(cell) == {"mean", "std", "per_seed"} and len(cell["per_seed"]) == 1
    assert "paper 0.0089" in (out / "report.md").read_text()
    # the cut muscle's share of the plain estimate, in every cell, from the real models
    assert set(res["l_share"]) == set(CELLS)
    assert all(np.isfinite(v["mean"]) for v in res["l_share"].values())
    # learning without r never verified, so it kept the intact run's store; with r it was deleted
    (carried,) = res["carried_samples"]
    assert carried > 20
    report = (out / "report.md").read_text()
    assert f"the intact run's {carried}–{carried} samples" in report
    assert res["a_prime_start"] == "substituted" and "A's substitution" in report
    assert res["tension_floor"] == "zero" and "`--tension-floor zero`" in report


@pytest.mark.slow
@pytest.mark.timeout(900)
def test_orderings_a_short_run_shows(results: tuple[Path, dict]) -> None:
    _, res = results
    e, c = res["estimator"], res["controller"]

    def m(table: dict, cell: str, method: str) -> float:
        return float(table[cell][method]["mean"])

    assert m(c, "no_rupture_after_ol", "without_r") < m(c, "no_rupture_before_ol", "without_r")
    assert m(e, "rupture_before_ol", "A_prime") < m(e, "rupture_before_ol", "plain")
    assert m(c, "rupture_after_ol_with_r", "with_r") < m(c, "rupture_after_ol_with_r", "without_r")
    assert m(e, "rupture_after_ol_with_r", "A_prime") < m(e, "rupture_after_ol_with_r", "plain")


@pytest.mark.slow
@pytest.mark.timeout(900)
def test_detection_and_verdicts(results: tuple[Path, dict]) -> None:
    _, res = results
    det = res["detection"]
    assert det["alarms_during_learning"] == [0]
    (a,), (b,) = det["a"], det["b"]
    # #1 and #2 are near twins (both flexors): a muscle over C besides #2 must be cleared as (c)
    assert a["detected"] and a["verdicts"]["2"] == "a"
    assert b["detected"] and b["verdicts"]["2"] == "b"
    for d in (a, b):
        assert all(v == "c" for k, v in d["verdicts"].items() if k != "2")
    assert abs(b["reinit_error_mm"]) < abs(b["reading_error_before_mm"]) / 3
