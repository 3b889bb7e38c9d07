"""The --quick variant of ``rmae experiment arm5``: one seed, short runs, the real arm5 twin with
its hidden effects, real training, the real detector and pull tests.

Checks the files and their shape, that the hidden effects put the errors before online learning
at the paper's order, what a 40 s learning run already shows, and the detection verdicts.
"""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from experiments.arm5.run import run_arm5
from experiments.arm5.seed import HIDDEN, Config
from experiments.elbow1 import CELLS
from rmae import blas_threads


@pytest.fixture(scope="module")
def results(tmp_path_factory: pytest.TempPathFactory) -> tuple[Path, dict]:
    blas_threads(1)
    out = tmp_path_factory.mktemp("arm5")
    run_arm5(out, Config.quick(), seeds=1, jobs=1, corrected=False)
    return out, json.loads((out / "results.json").read_text())


@pytest.mark.slow
@pytest.mark.timeout(900)
def test_files_and_structure(results: tuple[Path, dict]) -> None:
    out, res = results
    for name in ("results.json", "seeds.json", "report.md", "learning_curve.png", "errors.png"):
        assert (out / name).stat().st_size > 0
    assert set(res["estimator"]) == set(CELLS) and set(res["controller"]) == set(CELLS)
    assert set(res["estimator"]["no_rupture_after_ol"]) == {"plain"}
    assert set(res["estimator"]["rupture_after_ol_with_r"]) == {"plain", "A", "A_prime"}
    assert set(res["controller"]["rupture_before_ol"]) == {"without_r", "with_r"}
    cell = res["estimator"]["rupture_after_ol_with_r"]["A_prime"]
    assert set(cell) == {"mean", "std", "per_seed"} and len(cell["per_seed"]) == 1
    assert res["paper"]["estimator"]["no_rupture_before_ol"]["plain"] == 0.78
    assert set(res["orderings"]) >= {"ol_lowers_rmse_est", "ol_lowers_rmse_control"}
    # the hidden effects are written where a reader finds them
    assert len(res["hidden_effects"]) == len(HIDDEN)
    report = (out / "report.md").read_text()
    for name, _ in HIDDEN:
        assert name in report
    assert "(0.78)" in report and "Not run" in report  # no corrected-twin row in --quick
    assert res["rupture_kind"] == "motor_off" and res["quick"] is True


@pytest.mark.slow
@pytest.mark.timeout(900)
def test_the_hidden_effects_make_the_geometric_model_badly_wrong(
    results: tuple[Path, dict],
) -> None:
    _, res = results
    e, c = res["estimator"], res["controller"]
    assert e["no_rupture_before_ol"]["plain"]["mean"] >= 0.2
    assert c["no_rupture_before_ol"]["without_r"]["mean"] >= 0.2
    # a 40 s learning run already lowers both
    assert e["no_rupture_after_ol"]["plain"]["mean"] < e["no_rupture_before_ol"]["plain"]["mean"]
    assert (
        c["no_rupture_after_ol"]["without_r"]["mean"]
        < c["no_rupture_before_ol"]["without_r"]["mean"]
    )


@pytest.mark.slow
@pytest.mark.timeout(900)
def test_detection_verdicts_and_peaks(results: tuple[Path, dict]) -> None:
    _, res = results
    det = res["detection"]
    assert det["alarms_during_learning"] == [0]
    (off,), (b,) = det["motor_off"], det["b"]
    assert off["detected"] and off["verdicts"]["9"] == "a"
    assert b["detected"] and b["verdicts"]["8"] == "b"
    assert all(v == "c" for k, v in b["verdicts"].items() if k != "8")
    assert abs(b["reading_error_before_mm"]) > 40.0  # the wire caught ~57 mm short
    assert abs(b["reinit_error_mm"]) < abs(b["reading_error_before_mm"]) / 3
    assert b["peak_tension_n"] > 10.0 + 15.0  # the pull raises it well over f_bias + 10 N
    (peaks,) = res["peak_tension_n"]
    assert set(peaks) == {"ol_intact", "ol_rupture_without_r", "ol_rupture_with_r"}
    # the motor-off #9 carries only its motor's friction once broken
    assert peaks["ol_rupture_with_r"]["9"] < peaks["ol_intact"]["9"] / 2
