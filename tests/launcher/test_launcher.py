"""The launcher runs exactly the declared services as processes, reports deaths, stops cleanly."""

from __future__ import annotations

import io
import os
import re
import signal
import subprocess
import sys
import time
from pathlib import Path

import psutil
import pytest

from bus import request
from launcher import ComposeError, Launcher, ServiceDiedError
from launcher.compose import interpolate, nice_for_shares
from schemas import keys
from schemas import messages as m

from .launcher_dummies import write_compose

REPO = Path(__file__).resolve().parents[2]


def _env(project: Path) -> dict[str, str]:
    return {"PYTHONPATH": os.pathsep.join([str(project), str(REPO)])}


def _status(session, service: str, timeout_s: float = 15.0) -> m.Status:
    end = time.monotonic() + timeout_s
    while True:
        try:
            return request(session, keys.status("toy", service), None, m.Status, 0.5)
        except Exception:
            if time.monotonic() > end:
                raise
            time.sleep(0.1)


def test_runs_the_profile_with_rewritten_environment(project: Path) -> None:
    out = io.StringIO()
    launcher = Launcher(
        write_compose(project),
        profile="sim",
        lockstep=True,
        env=_env(project),
        state_dir=project / "state",
        log=out,
        color=False,
    )
    assert [s.name for s in launcher.services] == ["beta", "alpha"]  # depends_on first
    with launcher as up, up.session() as session:
        assert up.wait_alive(["alpha", "beta"], timeout_s=20) == set()
        assert up.wait_alive(["nobody"], timeout_s=0.3) == {"nobody"}
        alpha, beta = _status(session, "alpha"), _status(session, "beta")
        assert alpha.detail["RMAE_ZENOH_CONNECT"] == up.endpoint  # not tcp/zenohd:7447
        assert alpha.detail["RMAE_LOCKSTEP"] == "true" and beta.detail["RMAE_LOCKSTEP"] == "true"
        assert alpha.detail["RMAE_ROBOT"] == "toy"
        assert alpha.detail["ECHO_DATA"] == str(
            project / "state" / "volumes" / "alpha-data" / "store"
        )
        assert (project / "state" / "volumes" / "alpha-data").is_dir()
        assert set(up.running()) == {"router", "alpha", "beta"}
        # cpu_shares 128 = 1/8 of the default weight: nice 9 (1.25x per step), threads included
        assert os.getpriority(os.PRIO_PROCESS, up.pid("beta")) == 9
        assert os.getpriority(os.PRIO_PROCESS, up.pid("alpha")) == 0
        up.check()
        pids = [up.pid(n) for n in ("router", "alpha", "beta")]
    codes = launcher.stop()
    assert codes == {"router": 0, "alpha": 0, "beta": 0}
    assert not any(psutil.pid_exists(p) and psutil.Process(p).status() != "zombie" for p in pids)
    text = out.getvalue()
    assert (
        "alpha        | echo alpha starting" in text and "beta         | echo beta starting" in text
    )


def test_a_dying_service_is_reported_with_its_last_lines(project: Path) -> None:
    extra = 'crash:\n  image: test\n  command: ["python", "-m", "dummy_crash"]\n'
    out = io.StringIO()
    with Launcher(
        write_compose(project, extra),
        services=["beta", "crash"],
        env=_env(project),
        state_dir=project / "state",
        log=out,
        color=False,
    ) as up:
        assert up.wait(15.0), "the crash was not noticed"
        with pytest.raises(ServiceDiedError) as err:
            up.check()
        assert err.value.name == "crash" and err.value.returncode == 3
        assert "crash: giving up" in str(err.value)
        assert up.running()["beta"]
    assert "ERROR service crash exited with code 3" in out.getvalue()


def test_stop_kills_what_ignores_sigterm(project: Path) -> None:
    extra = 'stubborn:\n  image: test\n  command: ["python", "-m", "dummy_stubborn"]\n'
    out = io.StringIO()
    up = Launcher(
        write_compose(project, extra),
        services=["stubborn"],
        env=_env(project),
        stop_timeout_s=1.0,
        state_dir=project / "state",
        log=out,
        color=False,
    )
    with up:
        end = time.monotonic() + 10
        while "stubborn: ignoring SIGTERM" not in up.logs("stubborn") and time.monotonic() < end:
            time.sleep(0.05)
    assert up.stop()["stubborn"] == -signal.SIGKILL
    assert "stubborn ignored SIGTERM for 1 s: killing" in out.getvalue()


def test_kill_and_restart_one_service(project: Path) -> None:
    with (
        Launcher(
            write_compose(project),
            services=["beta"],
            env=_env(project),
            state_dir=project / "state",
            log=io.StringIO(),
        ) as up,
        up.session() as s,
    ):
        _status(s, "beta")
        assert up.kill("beta") == -signal.SIGKILL
        assert not up.failed.is_set()  # deliberate, not a failure
        time.sleep(0.3)  # the watcher has looked: nothing restarts a deliberate stop
        assert up.states()["beta"].state == "stopped" and up.states()["beta"].restarts == 0
        up.restart("beta")
        assert _status(s, "beta").service == "beta"
        assert up.states()["beta"].state == "running"


def test_plan_errors_are_named(project: Path) -> None:
    path = write_compose(project)
    with pytest.raises(ComposeError, match="unknown services"):
        Launcher(path, services=["nope"])
    assert [s.name for s in Launcher(path, profile="hw").services] == ["beta", "alpha", "hw-only"]
    assert [s.name for s in Launcher(path, services=["hw-only"]).services] == ["hw-only"]
    assert interpolate("${A:-x}/${B-y}/$$/${C}", {"A": "", "B": ""}) == "x//$/"
    with pytest.raises(ComposeError, match="required"):
        interpolate("${NEEDED:?set it}", {})


def test_rmae_up_stops_cleanly_on_sigint(project: Path) -> None:
    env = {**os.environ, **_env(project)}
    cmd = [
        sys.executable,
        "-m",
        "cli.up",
        "-f",
        str(write_compose(project)),
        "--no-color",
        "--state-dir",
        str(project / "state"),
        "--insecure",  # the dummies declare no identities
    ]
    proc = subprocess.Popen(
        cmd, env=env, cwd=REPO, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True
    )
    try:
        seen: list[str] = []
        end = time.monotonic() + 20
        while time.monotonic() < end and sum("up on robot toy" in x for x in seen) < 2:
            seen.append(proc.stdout.readline())  # type: ignore[union-attr]
        assert sum(f"echo {n} starting" in x for x in seen for n in ("alpha", "beta")) == 2
        assert sum("up on robot toy" in x for x in seen) == 2
        proc.send_signal(signal.SIGINT)
        rest, _ = proc.communicate(timeout=20)
        assert proc.returncode == 0, rest
        assert "all stopped" in rest
        assert "WARNING --insecure" in "".join(seen) and "INSECURE: this bus was open" in rest
        assert "[alpha] running, restarts 0" in rest
        assert re.search(r"alpha +in +\d+ +out +\d+ +rejects \{\}", rest), rest
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()


def test_a_killed_launcher_leaves_no_orphans(project: Path) -> None:
    script = (
        "import sys, time\n"
        "from launcher import Launcher\n"
        f"up = Launcher({str(write_compose(project))!r}, services=['beta'],\n"
        f"              env={_env(project)!r}, state_dir={str(project / 'st')!r}).start()\n"
        "print('pids', up.pid('router'), up.pid('beta'), flush=True)\n"
        "time.sleep(60)\n"
    )
    env = {**os.environ, **_env(project)}
    proc = subprocess.Popen(
        [sys.executable, "-c", script], env=env, stdout=subprocess.PIPE, text=True
    )
    try:
        line = ""
        end = time.monotonic() + 20
        while not line.startswith("pids") and time.monotonic() < end:
            line = proc.stdout.readline()  # type: ignore[union-attr]
        pids = [int(p) for p in line.split()[1:]]
        assert len(pids) == 2
        proc.kill()  # no chance to clean up
        proc.wait(5)
        end = time.monotonic() + 10
        while time.monotonic() < end and any(_alive(p) for p in pids):
            time.sleep(0.1)
        assert not any(_alive(p) for p in pids)
    finally:
        if proc.poll() is None:
            proc.kill()


def _alive(pid: int) -> bool:
    try:
        return psutil.Process(pid).status() != psutil.STATUS_ZOMBIE
    except psutil.NoSuchProcess:
        return False


@pytest.mark.parametrize(
    ("shares", "nice"), [(None, 0), (1024, 0), (4096, 0), (512, 3), (256, 6), (128, 9), (2, 19)]
)
def test_cpu_shares_become_the_nice_value_of_the_same_weight(shares, nice) -> None:
    assert nice_for_shares(shares) == nice


def test_bad_cpu_shares_are_named(project: Path) -> None:
    with pytest.raises(ComposeError, match="cpu_shares must be an integer"):
        Launcher(write_compose(project, "gamma:\n  image: test\n  command: x\n  cpu_shares: lots"))
