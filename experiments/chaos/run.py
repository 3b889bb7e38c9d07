"""``rmae chaos``: the whole experiment, chaos.json and report.md.

The model-store's crash trials and full disk run first (no system needed). Then the launcher
starts every service and the sim gateway on the secured bus, lock-step, in a state folder
under DIR, with the probe moving the arm; the kills, the intruder, the fuzz and the hostile
commands run in turn on that system. The load run starts the system again in real time beside
a CPU hog on every core (``--load-min``; 10 min in the full run, none in ``--quick``).
"""

from __future__ import annotations

import shutil
import time
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path
from typing import Any

from experiments.chaos import fuzz, store_crash, system
from experiments.chaos.kills import MOMENTS, QUICK_MOMENTS, TARGETS, KillRunner
from experiments.chaos.probe import ChaosProbe
from experiments.chaos.report import PARTS, write_outputs
from experiments.harness.driver import SERVICES, ScenarioSettings
from experiments.reporting import write_json
from schemas.robots import load_robot

QUICK_ENV = {"RMAE_LEARNER_INIT_EPOCHS": "30", "RMAE_DETECTOR_MIN_SAMPLES": "20",
             "RMAE_DETECTOR_N_DATA": "20"}  # fmt: skip


class ChaosFailedError(RuntimeError):
    """The system did not come up, or a part could not run."""


class ChaosOptionError(ValueError):
    """A choice that names nothing known (a kill target, a part, a fuzz key), or a run that
    cannot be resumed; ``option`` is the command-line option it came from."""

    def __init__(self, option: str, message: str) -> None:
        super().__init__(message)
        self.option = option


def plan_kills(quick: bool, targets: tuple[str, ...] | None = None) -> list[tuple[str, str]]:
    """Every target × every moment (quick: one kill per process, at its most telling moment)."""
    chosen = targets or TARGETS
    unknown = sorted(set(chosen) - set(TARGETS))
    if unknown:
        raise ChaosOptionError("--kill", f"unknown kill targets {unknown}; known: {list(TARGETS)}")
    if quick:
        return [(t, QUICK_MOMENTS[t]) for t in chosen]
    return [(t, m) for t in chosen for m in MOMENTS]


def run_chaos(
    robot: str,
    out: Path,
    quick: bool = False,
    seed: int = 0,
    load_min: float | None = None,
    fuzz_n: int | None = None,
    store_trials: int | None = None,
    targets: tuple[str, ...] | None = None,
    parts: tuple[str, ...] | None = None,
    fuzz_keys: tuple[str, ...] | None = None,
    resume: bool = False,
    echo: Any = print,
) -> dict[str, Any]:
    """The whole experiment, or only ``parts`` of it (``PARTS``; the others are reported as
    not run), the fuzz on ``fuzz_keys`` only if named. chaos.json is written after every
    fuzzed key, so a long fuzz that is stopped keeps the keys it finished."""
    load_robot(robot)  # a clear error for an unknown robot before anything starts
    chosen = set(parts or PARTS)
    unknown = sorted(chosen - set(PARTS))
    if unknown:
        raise ChaosOptionError("--part", f"unknown parts {unknown}; known: {list(PARTS)}")
    bad_keys = sorted(set(fuzz_keys or ()) - set(fuzz.KEY_NAMES))
    if bad_keys:
        raise ChaosOptionError(
            "--fuzz-key", f"unknown fuzz keys {bad_keys}; known: {list(fuzz.KEY_NAMES)}"
        )
    kills = plan_kills(quick, targets) if "kills" in chosen else []
    n_fuzz = fuzz_n if fuzz_n is not None else (1_000 if quick else 100_000)
    n_store = store_trials if store_trials is not None else (5 if quick else 200)
    minutes = load_min if load_min is not None else (0.0 if quick else 10.0)
    out.mkdir(parents=True, exist_ok=True)
    t_wall = time.monotonic()
    doc: dict[str, Any] = {"robot": robot, "quick": quick, "seed": seed,
                           "parts": [p for p in PARTS if p in chosen]}  # fmt: skip
    done = fuzzed_keys(out / "chaos.json", robot, seed, n_fuzz) if resume else {}
    todo = tuple(k for k in (fuzz_keys or fuzz.KEY_NAMES) if k not in done)
    if done:
        echo(f"resuming: {len(done)} keys already fuzzed in {out / 'chaos.json'}, "
             f"{len(todo)} to go")  # fmt: skip
    walls: dict[str, float] = {}
    doc["wall_s_parts"] = walls
    mark = _Clock(walls)
    if "store" in chosen:
        echo(f"model-store: {n_store} crashes mid-write, then a full disk")
        doc["store_crashes"] = store_crash.crash_trials(n_store, seed)
        doc["full_disk"] = store_crash.full_disk()
        mark("store")
    env = dict(QUICK_ENV) if quick else {}
    if chosen & {"kills", "intruder", "fuzz", "hostile"}:
        with _system(robot, out / "lockstep", True, env, seed) as (up, probe):
            mark("start")
            echo(f"system nominal after {time.monotonic() - t_wall:.0f} s; {len(kills)} kills")
            with up.session("operator") as operator:
                runner = KillRunner(up, probe, operator, echo)
                if "kills" in chosen:
                    doc["kills"] = []
                for target, moment in kills:
                    res = runner.run(target, moment)
                    doc["kills"].append(res)
                    back, err = res["back_to_nominal_s"], res["error"]
                    echo(f"  kill {target} @ {moment}: back in {back} s"
                         f"{'' if err is None else ' (' + err + ')'}")  # fmt: skip
            if "kills" in chosen:
                mark("kills")
            if "intruder" in chosen:
                echo("intruder")
                doc["intruder"] = system.intruder(up, probe)
                _settle(runner)
                mark("intruder")
            if "fuzz" in chosen:
                echo(f"fuzz: {n_fuzz} payloads per key, allowed and unauthorised")
                doc["fuzz"] = {"keys": dict(done), "complete": False}

                def keep(name: str, res: dict[str, Any]) -> None:
                    doc["fuzz"]["keys"][name] = res
                    write_json(out / "chaos.json", doc, indent=1)

                system.run_fuzz(up, probe, n_fuzz, seed, only=todo, on_key=keep, echo=echo)
                doc["fuzz"]["complete"] = True
                doc["fuzz"]["nominal_after"] = _settle(runner)
                mark("fuzz")
            if "hostile" in chosen:
                echo("hostile commands")
                doc["hostile"] = system.hostile(up, probe, 12.0 if quick else 60.0)
                doc["hostile"]["nominal_after"] = _settle(runner)
                mark("hostile")
            doc["services_log"] = str(out / "lockstep" / "services.log")
    if minutes > 0 and "load" in chosen:
        doc["load"] = _load(robot, out / "realtime", minutes, seed, echo)
        mark("load")
    else:
        doc["load"] = None
    doc["wall_s"] = round(time.monotonic() - t_wall, 1)
    write_outputs(out, doc)
    echo(f"wrote {out / 'chaos.json'} and {out / 'report.md'} in {doc['wall_s']:.0f} s")
    return doc


def fuzzed_keys(path: Path, robot: str, seed: int, n: int) -> dict[str, Any]:
    """The keys a stopped run at ``path`` finished, if it fuzzed the same robot with the same
    seed and ``n`` payloads per key; else a clear error (mixing runs would mix figures)."""
    import json

    if not path.exists():
        return {}
    try:
        old = json.loads(path.read_text())
    except (OSError, json.JSONDecodeError) as exc:
        raise ChaosOptionError("--resume", f"cannot resume from {path}: {exc}") from None
    if (old.get("robot"), old.get("seed")) != (robot, seed):
        raise ChaosOptionError("--resume", f"cannot resume from {path}: it is robot "
                               f"{old.get('robot')!r} seed {old.get('seed')}, not {robot!r} "
                               f"seed {seed}")  # fmt: skip
    keys_done = (old.get("fuzz") or {}).get("keys") or {}
    other_n = sorted({r["payloads"] for r in keys_done.values()} - {n})
    if other_n:
        raise ChaosOptionError(
            "--resume", f"cannot resume from {path}: its keys had {other_n} payloads, not {n}"
        )
    return dict(keys_done)


class _Clock:
    """Wall seconds of each part, into ``parts``."""

    def __init__(self, parts: dict[str, float]) -> None:
        self.parts, self.t = parts, time.monotonic()

    def __call__(self, name: str) -> None:
        now = time.monotonic()
        self.parts[name] = round(now - self.t, 1)
        self.t = now


def _settle(runner: KillRunner) -> bool:
    return runner.wait_nominal(None, time.monotonic(), 60.0) is not None


def _load(robot: str, out: Path, minutes: float, seed: int, echo: Any) -> dict[str, Any]:
    from experiments.detection.conditions import cpu_hog

    with _system(robot, out, False, {}, seed) as (_up, probe):
        echo(f"load: {minutes:g} min in real time beside a CPU hog on every core")
        with cpu_hog() as pids:
            res = system.load_run(probe, minutes)
            res["hog_processes"] = len(pids)
    return res


@contextmanager
def _system(robot: str, out: Path, lockstep: bool, env: dict[str, str],
            seed: int) -> Iterator[tuple[Any, ChaosProbe]]:  # fmt: skip
    from launcher.core import Launcher

    out.mkdir(parents=True, exist_ok=True)
    state = out / "state"
    if state.exists():
        shutil.rmtree(state)
    with (out / "services.log").open("w") as log_file:
        up = Launcher(profile="sim", lockstep=lockstep, robot=robot, env=env, state_dir=state,
                      log=log_file, color=False, secure=True,
                      credentials_dir=state / "credentials")  # fmt: skip
        with up:
            if up.wait_alive(list(SERVICES), robot=robot, timeout_s=90.0):
                raise ChaosFailedError("services not alive after 90 s")
            settings = ScenarioSettings(robot=robot, **up.client_settings("scenario"))
            with ChaosProbe(settings, seed=seed) as probe:
                end = time.monotonic() + 300.0
                while probe.model_version() is None:
                    if time.monotonic() > end:
                        raise ChaosFailedError("no model within 300 s")
                    time.sleep(0.2)
                yield up, probe
