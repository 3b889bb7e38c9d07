"""``rmae chaos`` in parts: the choice of parts and fuzz keys, resuming a stopped fuzz, the
report of a partial run, and requests sent so that no service queue drops one unseen."""

from __future__ import annotations

import json
import threading
import time

import pytest
import zenoh

from bus import build_config
from bus.router import free_tcp_endpoint, router
from experiments.chaos import fuzz
from experiments.chaos.report import markdown
from experiments.chaos.run import fuzzed_keys, run_chaos


def _key_result(n: int) -> dict:
    return {"payloads": n, "payloads_unauthorised": n, "identity": "gateway",
            "identity_allowed": True, "crashes": 0, "actuations": 0,
            "rejects_by_reason": {"detector/sensors:msgpack": n}, "wall_s": 2.0}  # fmt: skip


def test_unknown_parts_and_keys_are_refused_before_anything_runs(tmp_path) -> None:
    with pytest.raises(ValueError, match="unknown parts"):
        run_chaos("elbow1", tmp_path, parts=("fuzz", "kils"), echo=lambda *_: None)
    with pytest.raises(ValueError, match="unknown fuzz keys"):
        run_chaos("elbow1", tmp_path, parts=("fuzz",), fuzz_keys=("sensor",),
                  echo=lambda *_: None)  # fmt: skip
    assert not (tmp_path / "chaos.json").exists()


def test_resume_takes_the_finished_keys_of_the_same_run_only(tmp_path) -> None:
    path = tmp_path / "chaos.json"
    assert fuzzed_keys(path, "elbow1", 0, 100) == {}
    path.write_text(json.dumps({"robot": "elbow1", "seed": 0,
                                "fuzz": {"keys": {"sensors": _key_result(100)}}}))  # fmt: skip
    assert list(fuzzed_keys(path, "elbow1", 0, 100)) == ["sensors"]
    with pytest.raises(ValueError, match="not 'arm5'"):
        fuzzed_keys(path, "arm5", 0, 100)
    with pytest.raises(ValueError, match=r"\[100\] payloads, not 1000"):
        fuzzed_keys(path, "elbow1", 0, 1000)
    path.write_text("{torn")
    with pytest.raises(ValueError, match="cannot resume"):
        fuzzed_keys(path, "elbow1", 0, 100)
    with pytest.raises(ValueError, match="cannot resume"):
        run_chaos("elbow1", tmp_path, parts=("fuzz",), resume=True, echo=lambda *_: None)


def test_a_partial_run_reports_what_it_ran_and_what_it_did_not() -> None:
    doc = {"robot": "elbow1", "quick": False, "wall_s": 12.0, "parts": ["fuzz"],
           "fuzz": {"keys": {"sensors": _key_result(100), "target": _key_result(100)},
                    "complete": True, "nominal_after": True}}  # fmt: skip
    text = "\n".join(markdown(doc))
    skipped = "store, kills, intruder, hostile, load"
    assert f"Parts not run (`--part` chose the others): {skipped}" in text
    assert "## Fuzz" in text and "## Kills" not in text and "## Model-store" not in text
    assert "| sensors | gateway | 100 | 0 | 0 | 100 | 2.0 |" in text
    assert "400 payloads in 4 s of sending and settling (100 per second)" in text


def test_allowed_requests_never_overflow_a_small_queue_and_denied_ones_end_quickly() -> None:
    """A queryable that answers slowly from a queue of 16, as a service's: every request of a
    windowed stream is answered; a key nobody answers costs one short timeout per burst."""
    ep = free_tcp_endpoint()
    answered, in_flight, worst = [0], [0], [0]
    lock = threading.Condition()

    def on_query(query: zenoh.Query) -> None:
        with lock:
            in_flight[0] += 1
            worst[0] = max(worst[0], in_flight[0])

        def answer() -> None:
            time.sleep(0.002)
            with query:
                query.reply(query.key_expr, b"ok")
            with lock:
                in_flight[0] -= 1
                answered[0] += 1

        threading.Thread(target=answer, daemon=True).start()

    items = [("random", bytes([i % 256]), "application/msgpack") for i in range(300)]
    with router([ep]), zenoh.open(build_config(connect=[ep])) as srv:
        srv.declare_queryable("fuzz/answered", on_query, complete=True)
        with zenoh.open(build_config(connect=[ep])) as cli:
            time.sleep(0.5)
            assert fuzz.send_requests(cli, "fuzz/answered", items, answered=True) == 300
            t0 = time.monotonic()
            assert fuzz.send_requests(cli, "fuzz/nobody", items[:50], answered=False) == 0
            denied_s = time.monotonic() - t0
    assert answered[0] == 300
    assert worst[0] <= fuzz.WINDOW < 16
    assert denied_s < 3 * fuzz.DENIED_TIMEOUT_S + 1.0
