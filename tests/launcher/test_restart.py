"""The launcher restarts services as their compose ``restart`` policy says, with a backoff."""

from __future__ import annotations

import io
import os
import re
import signal
import time
from pathlib import Path

import pytest

from launcher import Launcher
from launcher.compose import ComposeError, RestartPolicy, parse_restart

from .launcher_dummies import write_compose
from .test_launcher import _env, _status

ECHOES = """
gamma:
  image: test
  restart: unless-stopped
  command: ["python", "-m", "dummy_echo"]
  environment: {RMAE_ROBOT: toy, ECHO_NAME: gamma}
delta:
  image: test
  restart: "no"
  command: ["python", "-m", "dummy_echo"]
  environment: {RMAE_ROBOT: toy, ECHO_NAME: delta}
"""


def _crash(policy: str) -> str:
    command = '["python", "-m", "dummy_crash"]'
    return f'crash:\n  image: test\n  restart: "{policy}"\n  command: {command}\n'


def _wait(predicate, timeout_s: float) -> bool:
    end = time.monotonic() + timeout_s
    while time.monotonic() < end:
        if predicate():
            return True
        time.sleep(0.05)
    return predicate()


def test_a_killed_service_comes_back_and_a_no_policy_one_stays_dead(project: Path) -> None:
    out = io.StringIO()
    with (
        Launcher(
            write_compose(project, ECHOES),
            services=["gamma", "delta"],
            env=_env(project),
            state_dir=project / "state",
            log=out,
            color=False,
        ) as up,
        up.session() as s,
    ):
        assert _status(s, "gamma").service == "gamma" and _status(s, "delta")
        before = up.pid("gamma")
        os.killpg(before, signal.SIGKILL)  # a crash, not the launcher's own kill()
        os.killpg(up.pid("delta"), signal.SIGKILL)
        assert _wait(lambda: up.states()["gamma"].restarts == 1, 10), out.getvalue()
        assert up.pid("gamma") != before
        assert _status(s, "gamma").service == "gamma"  # back on the bus
        assert up.wait(5.0)  # delta's death is a failure: it stays down
        states = up.states()
        assert states["gamma"].state == "running" and states["gamma"].last_exit == -9
        assert states["delta"].state == "down" and states["delta"].restarts == 0
        assert not up.running()["delta"]
    text = out.getvalue()
    assert re.search(r"service gamma exited with code -9 .*restart 1 in 0.5 s", text), text
    assert "restarted gamma (restart 1" in text
    assert "delta exited with code -9" in text and "restart: no: it stays down" in text


def test_a_crash_loop_backs_off_then_gives_up(project: Path) -> None:
    out = io.StringIO()
    up = Launcher(
        write_compose(project, _crash("on-failure:3")),
        services=["crash"],
        env=_env(project),
        state_dir=project / "state",
        log=out,
        color=False,
        restart_backoff_s=(0.2, 0.6),
    )
    t0 = time.monotonic()
    with up:
        assert up.wait(20.0), out.getvalue()  # failed once the retries are spent
        took = time.monotonic() - t0
    text = out.getvalue()
    delays = [float(d) for d in re.findall(r"restart \d in ([\d.]+) s", text)]
    assert delays == [0.2, 0.4, 0.6], text  # doubling, capped
    assert up.states()["crash"].restarts == 3 and up.states()["crash"].state == "down"
    assert "3 restarts spent: it stays down" in text
    assert len(re.findall(r"^crash +\| crash: giving up$", text, re.M)) == 4  # four runs
    assert took >= 4 * 0.5 + sum(delays)  # four runs of 0.5 s each and the waits between


def test_the_backoff_starts_over_after_a_long_enough_run(project: Path) -> None:
    out = io.StringIO()
    up = Launcher(
        write_compose(project, _crash("on-failure:2")),
        services=["crash"],
        env=_env(project),
        state_dir=project / "state",
        log=out,
        color=False,
        restart_backoff_s=(0.2, 10.0),
        restart_reset_s=0.3,  # each run of the crash dummy lasts 0.5 s
    )
    with up:
        assert up.wait(20.0), out.getvalue()
    assert re.findall(r"restart \d in ([\d.]+) s", out.getvalue()) == ["0.2", "0.2"]


def test_stopping_cancels_a_pending_restart(project: Path) -> None:
    out = io.StringIO()
    up = Launcher(
        write_compose(project, _crash("always")),
        services=["crash"],
        env=_env(project),
        state_dir=project / "state",
        log=out,
        color=False,
        restart_backoff_s=(1.5, 10.0),
    )
    with up:
        assert _wait(lambda: "restart 1 in 1.5 s" in out.getvalue(), 10), out.getvalue()
    time.sleep(2.0)
    assert "restarted crash" not in out.getvalue()
    assert not up.failed.is_set()


@pytest.mark.parametrize(
    ("raw", "policy"),
    [
        (None, RestartPolicy("no")),
        (False, RestartPolicy("no")),  # YAML's unquoted no
        ("no", RestartPolicy("no")),
        ("always", RestartPolicy("always")),
        ("unless-stopped", RestartPolicy("unless-stopped")),
        ("on-failure", RestartPolicy("on-failure")),
        ("on-failure:5", RestartPolicy("on-failure", 5)),
    ],
)
def test_restart_policies_parse(raw, policy) -> None:
    assert parse_restart(raw, "x") == policy


@pytest.mark.parametrize("raw", ["sometimes", "on-failure:x", "on-failure:-1", "always:3"])
def test_bad_restart_policies_are_named(raw) -> None:
    with pytest.raises(ComposeError, match="restart|on-failure"):
        parse_restart(raw, "compose.yaml: services.x")


def test_policies_decide_by_exit_code_and_count() -> None:
    assert not RestartPolicy("no").restarts_after(1, 0)
    assert RestartPolicy("always").restarts_after(0, 100)
    assert not RestartPolicy("on-failure").restarts_after(0, 0)
    assert RestartPolicy("on-failure", 2).restarts_after(-9, 1)
    assert not RestartPolicy("on-failure", 2).restarts_after(1, 2)
