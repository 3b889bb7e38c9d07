"""``rmae analyze`` options on the recorded live run: parameters from another run, a model file,
frame choice, and bad input refused by name."""

from __future__ import annotations

import json
from dataclasses import replace

import pytest
from typer.testing import CliRunner

from bus.model_codec import decode_model
from cli.main import app
from experiments.analysis import AnalyzeInputError, RecordedLog, read_log, rerun
from experiments.analysis.rerun import AnalysisParams, load_params_file
from rmae.model import RmaeModel
from tests.analyze.conftest import LIVE_DETECTOR


def _run(*args):
    return CliRunner().invoke(app, ["analyze", *map(str, args)])


def test_params_tuned_on_one_run_are_checked_on_another(live, tmp_path):
    first = tmp_path / "first"
    assert _run(live.recording, "--out", first, "--detector-params", LIVE_DETECTOR,
                "--no-plots").exit_code == 0  # fmt: skip
    saved = json.loads((first / "detector_params.json").read_text())
    assert saved["min_samples"] == 5 and saved["verify_timeout_s"] == 1.0
    # a threshold no d_j reaches, and the model-free guard off: the learned detector alone
    strict = {**saved, "c_thre": 1.0e6, "guard": False}
    (tmp_path / "strict.json").write_text(json.dumps(strict))
    res = _run(live.recording, "--out", tmp_path / "second", "--no-plots",
               "--detector-params", tmp_path / "strict.json")  # fmt: skip
    assert res.exit_code == 0, res.output
    summary = json.loads((tmp_path / "second" / "analysis.json").read_text())
    assert summary["params"]["c_thre"] == 1.0e6 and summary["params"]["guard"] is False
    assert summary["detections"] == [] and not summary["live"]["within_one_frame"]
    # with the guard on, the cut is still raised whatever C is: its tension collapsed
    (tmp_path / "high_c.json").write_text(json.dumps({**saved, "c_thre": 1.0e6}))
    res = _run(live.recording, "--out", tmp_path / "third", "--no-plots",
               "--detector-params", tmp_path / "high_c.json")  # fmt: skip
    assert res.exit_code == 0, res.output
    assert json.loads((tmp_path / "third" / "analysis.json").read_text())["detections"]


def _summary(out):
    return json.loads((out / "analysis.json").read_text())


def test_a_model_file_starts_or_replaces_the_logs_models(live, tmp_path):
    log = read_log(live.recording)
    first = decode_model(log.models[0], log.spec)
    path = first.save(tmp_path / "m.rmae")
    assert RmaeModel.load(path).version == first.version
    common = ["--model", path, "--no-plots", "--detector-params", LIVE_DETECTOR]
    res = _run(live.recording, "--out", tmp_path / "o", *common, "--no-log-models")
    assert res.exit_code == 0, res.output
    assert [m["origin"] for m in _summary(tmp_path / "o")["models_used"]] == ["file"]
    res = _run(live.recording, "--out", tmp_path / "p", *common)
    assert res.exit_code == 0, res.output
    used = _summary(tmp_path / "p")["models_used"]
    assert used[0]["origin"] == "file" and len(used) == len(log.models), "v1 is not applied twice"
    assert _summary(tmp_path / "p")["live"]["within_one_frame"]


def test_a_log_without_its_first_model_is_named(live, tmp_path):
    log = read_log(live.recording)
    late = RecordedLog(log.path, log.spec, [e for e in log.events if e.msg is not log.models[0]],
                       log.live_anomaly)  # fmt: skip
    params = AnalysisParams().with_overrides(load_params_file(LIVE_DETECTOR))
    a = rerun(late, replace(params, method="plain", estimate_every=50))
    (warning,) = a.warnings()
    assert "before any model" in warning and "--model" in warning


def test_a_log_without_models_needs_a_model_file(tmp_path, recording_without_models):
    res = _run(recording_without_models, "--out", tmp_path / "x")
    assert res.exit_code == 2 and "nothing analysed" in res.output and "--model" in res.output


def test_all_frames_or_the_answered_ones(live):
    log = read_log(live.recording)
    params = AnalysisParams().with_overrides(load_params_file(LIVE_DETECTOR))
    params = replace(params, method="plain", estimate_every=10)
    answered = rerun(log, params, frames="answered")
    every = rerun(log, params, frames="all")
    assert answered.frame_choice == "answered" and every.frame_choice == "all"
    assert len(every.seq) >= len(answered.seq)
    seqs = [a.answers_seq for a in log.live_anomaly]
    assert set(answered.seq) <= set(range(min(seqs), max(seqs) + 1)), "the span it reported"


def test_bad_input_is_refused_by_name(live, tmp_path):
    res = _run(tmp_path / "nothing.mcap", "--out", tmp_path / "x")
    assert res.exit_code == 2 and "does not exist" in res.output
    res = _run(live.recording, "--out", tmp_path / "x", "--detector-params", '{"c_thr": 3}')
    assert res.exit_code == 2 and "unknown detector parameters ['c_thr']" in res.output
    res = _run(live.recording, "--out", tmp_path / "x", "--detector-params", "[1]")
    assert res.exit_code == 2 and "JSON object" in res.output
    res = _run(live.recording, "--out", tmp_path / "x", "--model", tmp_path / "none.rmae")
    assert res.exit_code == 2 and "--model" in res.output
    res = _run(live.recording, "--out", tmp_path / "x", "--frames", "some")
    assert res.exit_code != 0 and "auto, all or answered" in res.output
    log = read_log(live.recording)
    without_reports = RecordedLog(log.path, log.spec, log.events)
    with pytest.raises(AnalyzeInputError, match="no anomaly reports"):
        rerun(without_reports, frames="answered")
