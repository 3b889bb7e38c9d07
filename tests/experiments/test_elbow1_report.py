"""The report's "How it was run" notes follow the options the seeds ran with."""

from __future__ import annotations

from dataclasses import replace

from experiments.report import ELBOW1_F_BIAS_N, _notes

BASE = {
    "anchor": {"kind": "none", "theta_rad": [], "l_mm": []},
    "carried_samples": [0],
    "a_prime_start": "reading",
}


def test_notes_name_the_tension_terms_and_the_rupture_hold() -> None:
    plain = _notes({**BASE, "tension_floor": "zero", "rupture_hold_mm": None})
    assert "w1‖f‖ (`--tension-floor zero`)" in plain
    assert "stays at its value at the rupture" in plain
    held = _notes({**BASE, "tension_floor": "bias", "rupture_hold_mm": 100.0})
    assert "w1‖f − f_bias‖ (`--tension-floor bias`" in held
    assert "stays at 100 mm." in held and "at its value" not in held
    assert "--tension-bound" not in held
    bound = _notes({**BASE, "tension_bound": "bias"})
    assert "No planned tension under f_bias" in bound and "`--tension-bound bias`" in bound
    # results written before these options were recorded read as the defaults
    assert _notes(BASE) == plain


def test_notes_name_the_bias() -> None:
    own = _notes(BASE)
    assert f"f_bias = {ELBOW1_F_BIAS_N:g} N (elbow1's)." in own and "--f-bias-n" not in own
    assert "f_bias = 3 N (`--f-bias-n`" in _notes({**BASE, "f_bias_n": 3.0})


def test_notes_name_the_online_step_size() -> None:
    own = _notes(BASE)
    assert "Adam, lr 0.001 (Adam's default; the paper gives none)." in own
    assert "--online-lr" not in own
    assert "lr 0.0003 (`--online-lr`; the default is 0.001)." in _notes({**BASE, "online_lr": 3e-4})


def test_the_step_size_reaches_the_seed_and_a_bad_one_is_refused(monkeypatch, tmp_path) -> None:
    from typer.testing import CliRunner

    from cli.experiment import app
    from experiments import elbow1, run

    monkeypatch.setattr(elbow1.Elbow1, "run", lambda self: self.out)  # only the set-up
    configs: list[elbow1.Config] = []

    def fake_run(out, cfg, *args, **kw):  # the config the command built, no seeds run
        configs.append(cfg)
        (out / "report.md").write_text("")
        return {"elapsed_s": 0.0}

    monkeypatch.setattr(run, "run_elbow1", fake_run)
    for extra in (["--online-lr", "3e-4"], []):
        res = CliRunner().invoke(app, ["elbow1", "--out", str(tmp_path), "--quick", *extra])
        assert res.exit_code == 0, res.output
    with_lr, default = configs
    # the defaults build the quick preset itself; --online-lr changes its step size alone
    assert default == elbow1.Config.quick()
    assert with_lr == replace(default, online=replace(default.online, lr=3e-4))
    assert elbow1.Elbow1(0, with_lr).run()["online_lr"] == 3e-4
    assert elbow1.Elbow1(0, default).run()["online_lr"] == elbow1.Config().online.lr
    res = CliRunner().invoke(app, ["elbow1", "--out", str(tmp_path), "--online-lr", "0"])
    assert res.exit_code != 0 and "--online-lr" in res.output
    assert not (tmp_path / "results.json").exists()


def _seed(est: dict, ctl: dict) -> dict:
    """A seed's cells: est {cell: {method: x}}, ctl {cell: (without_r, with_r)}."""
    return {
        "estimator": est,
        "controller": {c: {"without_r": wo, "with_r": w} for c, (wo, w) in ctl.items()},
    }


def test_ordering_details_say_which_column_and_which_cell() -> None:
    from experiments.report import ordering_details

    est = {
        "rupture_before_ol": {"plain": 0.3, "A": 0.05, "A_prime": 0.004},
        "rupture_after_ol_without_r": {"plain": 0.02, "A": 0.02, "A_prime": 0.01},
        "rupture_after_ol_with_r": {"plain": 0.2, "A": 0.03, "A_prime": 0.005},
    }
    ctl = {
        "rupture_before_ol": (0.05, 0.02),
        "rupture_after_ol_without_r": (0.04, 0.045),
        "rupture_after_ol_with_r": (0.03, 0.01),
    }
    other = {**est, "rupture_before_ol": {"plain": 0.3, "A": 0.05, "A_prime": 0.04}}
    d = ordering_details([_seed(est, ctl), _seed(other, ctl)])
    assert d["controller_with_r_beats_without_r"] == {
        "rupture_before_ol": 2,
        "rupture_after_ol_without_r": 0,
        "rupture_after_ol_with_r": 2,
    }
    assert d["Aprime_after_ol_with_r_beaten_by"] == {"rupture_before_ol/A_prime": 1}
