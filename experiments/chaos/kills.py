"""The kill matrix: SIGKILL one process at a chosen moment and time the way back to nominal.

Moments: ``steady`` (the arm moving, nothing else going on), ``update`` (the moment a new
model version reaches the bus: the learner has just updated, every follower and the
model-store's write take it now), ``verifying`` (a pull test on an intact muscle, asked for as
the operator, with the verifier holding authority at the gateway).

A service is SIGKILLed through its process group and comes back by compose's restart policy
(the launcher's backoff); the router, which the launcher runs itself, is started again on its
endpoint after the kill. Nominal is, all at one poll: every service holds its liveliness token
and answers its status, the killed one as a new process; the gateway's answered frame moves on
with the controller holding authority and the watchdog not holding; no service's error count
grows; every service on one model version (at or past the one before the kill) and on the
rupture-state version of before the kill. A kill is back when nominal holds, and the
back-to-nominal time runs from the SIGKILL.

Stale actuations: commands the gateway applied while the authority's process was dead (from
0.3 s after its kill, when nothing it sent can still be in flight, until its new process
answers), counted by the gateway's ``applied``; holds by the watchdog are not commands.
Lost: snapshots listed before and missing after, a rupture state gone back, the learner's
stored samples fewer than before.
"""

from __future__ import annotations

import contextlib
import os
import signal
import threading
import time
from typing import Any

from experiments.chaos.probe import ChaosProbe
from experiments.harness.driver import SERVICES
from schemas.messages import Reply, Status, VerifyRequest

TARGETS = ("router", *SERVICES)
MOMENTS = ("steady", "update", "verifying")
QUICK_MOMENTS = {"router": "steady", "gateway": "steady", "model_store": "update",
                 "learner": "update", "controller": "steady", "estimator": "steady",
                 "detector": "steady", "verifier": "verifying"}  # fmt: skip
TARGET_S = {"router": 10.0}  # back-to-nominal targets [s]; every other process 3 s
NOMINAL_TIMEOUT_S = 60.0
# bus name -> the launcher's process (compose service) name, where they differ
PROCESS = {"gateway": "gateway-sim", "model_store": "model-store"}


def target_s(target: str) -> float:
    return TARGET_S.get(target, 3.0)


class KillRunner:
    """Runs kills one after another on a running system (the launcher and the probe)."""

    def __init__(self, launcher: Any, probe: ChaosProbe, operator: Any, echo: Any) -> None:
        self.up, self.probe, self.operator, self.echo = launcher, probe, operator, echo
        self.events: list[dict[str, Any]] = []

    # --- one kill ------------------------------------------------------------------------------
    def run(self, target: str, moment: str) -> dict[str, Any]:
        self.events = []
        self._backoff_reset(target)
        base = self.wait_nominal(None, time.monotonic(), 90.0)
        if base is None:
            return self._result(target, moment, None, {}, error="not nominal before the kill")
        before = self._state()
        ready = self._reach(moment)
        if ready is not None:
            return self._result(target, moment, None, before, error=ready)
        before = {**self._state(), "errors": base["errors"]}
        t0 = time.monotonic()
        self._mark(t0, "kill", target=target, moment=moment)
        self._kill(target)
        stale = self._stale_window(target, before)
        got = self.wait_nominal(target, t0, NOMINAL_TIMEOUT_S, restarts=before["restarts"])
        if got is None:
            return self._result(target, moment, None, before, stale, error="not nominal in 60 s")
        self._mark(t0 + got["t_s"], "nominal")
        time.sleep(1.0)  # the timeline goes on a little past nominal
        after = self._state()
        lost = self._lost(before, after)
        # every service on one rupture state (nominal) no older than before and with the same r:
        # the verification a "verifying" kill interrupts may end in (c), which bumps the version
        # and changes no muscle
        recovered = (
            got["rupture_version"] is not None
            and got["rupture_version"] >= (before["rupture_version"] or 0)
            and after["rupture_r"] == before["rupture_r"]
            and got["model_version"] is not None
            and (before["model_version"] is None or got["model_version"] >= before["model_version"])
        )
        return self._result(target, moment, got["t_s"], before, stale, recovered, lost, got)

    def _result(self, target: str, moment: str, back: float | None, before: dict[str, Any],
                stale: int | None = None, recovered: bool = False,
                lost: dict[str, int] | None = None, got: dict[str, Any] | None = None,
                error: str | None = None) -> dict[str, Any]:  # fmt: skip
        return {
            "target": target,
            "moment": moment,
            "back_to_nominal_s": None if back is None else round(back, 2),
            "target_s": target_s(target),
            "state_recovered": recovered,
            "authority_back": bool(got and got["authority"] == "controller"),
            "stale_actuations": stale,
            "lost": lost,
            "versions_before": {k: before.get(k) for k in ("model_version", "rupture_version")},
            "versions_after": None if got is None else
            {k: got[k] for k in ("model_version", "rupture_version")},
            "error": error,
            "timeline": self._timeline(),
        }  # fmt: skip

    def _timeline(self) -> dict[str, Any]:
        """Frames per second seen by the probe around the kill, and the events, in wall seconds
        since the kill."""
        t0 = next((e["t_wall"] for e in self.events if e["event"] == "kill"), None)
        if t0 is None:
            return {"events": [], "t_s": [], "frames_per_s": []}
        end = max(e["t_wall"] for e in self.events) + 1.0
        with self.probe.lock:
            times = [w for w, _ in self.probe.trace if t0 - 2.0 <= w <= end]
        step = 0.1
        bins = int((end - (t0 - 2.0)) / step) + 1
        counts = [0] * bins
        for w in times:
            counts[min(bins - 1, int((w - (t0 - 2.0)) / step))] += 1
        return {
            "events": [{"t_s": round(e["t_wall"] - t0, 3), "event": e["event"]}
                       for e in self.events],
            "t_s": [round(-2.0 + k * step, 2) for k in range(bins)],
            "frames_per_s": [c / step for c in counts],
        }  # fmt: skip

    # --- the moment ----------------------------------------------------------------------------
    def _reach(self, moment: str) -> str | None:
        """Wait for the moment; None when it came, else why not."""
        p = self.probe
        if moment == "steady":
            time.sleep(0.5)
            return None
        if moment == "update":
            p.model_seen.clear()
            if not p.model_seen.wait(60.0):
                return "no model update within 60 s"
            self._mark(time.monotonic(), "model_update", version=p.model_version())
            return None
        # verifying: a pull test of muscle 1 (intact) as the operator; its reply comes after
        threading.Thread(target=self._verify, daemon=True).start()
        end = time.monotonic() + 20.0
        while time.monotonic() < end:
            gw = p.status_of("gateway", 0.5)
            if gw is not None and gw.detail.get("authority") == "verifier":
                self._mark(time.monotonic(), "verifier_holds_authority")
                return None
            time.sleep(0.02)
        return "the verifier did not take authority within 20 s"

    def _verify(self) -> None:
        from bus import request
        from schemas import keys

        key = keys.svc(self.probe.robot, "verifier", "verify")
        # a verifier killed mid-test answers nothing: the kill's own figures say what followed
        with contextlib.suppress(Exception):
            request(self.operator, key, VerifyRequest(muscles=[1]), Reply, timeout_s=30.0)

    def _backoff_reset(self, target: str) -> None:
        """Wait until ``target`` has run the launcher's ``restart_reset_s`` since its last start.
        The restart backoff doubles for a service that crashes again sooner (0.5, 1, 2 s … as
        compose does): the matrix kills each process three times in a row, and each kill is to
        measure a crash, not a crash loop."""
        run = self.up.states().get(_proc(target))
        if target == "router" or run is None:
            return
        wait = run.started_at + self.up.restart_reset_s - time.monotonic()
        if wait > 0:
            time.sleep(wait)

    # --- the kill ------------------------------------------------------------------------------
    def _kill(self, target: str) -> None:
        if target == "router":
            self.up.kill("router")
            self.up.restart("router")  # compose restarts zenohd; the launcher runs it itself
            return
        os.killpg(self.up.pid(_proc(target)), signal.SIGKILL)  # unasked: the restart policy acts

    def _stale_window(self, target: str, before: dict[str, Any]) -> int | None:
        """Commands of ``target`` (the controller or the verifier) the gateway applied while its
        process was dead: from 0.3 s after the kill, when nothing it sent can still be in
        flight, until its new process holds its liveliness token. None for other targets."""
        if target not in ("controller", "verifier"):
            return None
        time.sleep(0.3)
        start = self._applied(target)
        end_at = time.monotonic() + 15.0
        while time.monotonic() < end_at:
            st = self.up.states().get(_proc(target))
            restarted = st is not None and st.restarts > before["restarts"].get(_proc(target), 0)
            if restarted and target in self.probe.alive():
                break
            time.sleep(0.02)
        stop = self._applied(target)
        self._mark(time.monotonic(), "back_on_bus", target=target)
        return None if start is None or stop is None else stop - start

    # --- nominal -------------------------------------------------------------------------------
    def wait_nominal(self, killed: str | None, t0: float, timeout_s: float,
                     restarts: dict[str, int] | None = None) -> dict[str, Any] | None:  # fmt: skip
        """Poll until nominal; the poll's figures, with ``t_s`` since ``t0``; None on timeout."""
        last: dict[str, Any] | None = None
        end = time.monotonic() + timeout_s
        while time.monotonic() < end:
            now = self._poll()
            if killed is not None and killed != "router":
                st = self.up.states().get(_proc(killed))
                if st is None or st.restarts <= (restarts or {}).get(_proc(killed), 0):
                    now["ok"] = False
            if last is not None and now["ok"] and last["ok"]:
                moving = now["answered_seq"] > last["answered_seq"]
                quiet = all(now["errors"].get(k, 0) <= v for k, v in last["errors"].items())
                if moving and quiet:
                    return {**now, "t_s": time.monotonic() - t0}
            last = now
            time.sleep(0.05)
        return None

    def _poll(self) -> dict[str, Any]:
        p = self.probe
        alive = p.alive()
        st = p.statuses(SERVICES, timeout_s=0.5)
        ok = alive >= set(SERVICES) and all(s is not None for s in st.values())
        models = {s.model_version for n, s in st.items() if s is not None and n != "gateway"}
        ruptures = {s.rupture_version for s in st.values() if s is not None}
        gw = st.get("gateway")
        detail = {} if gw is None else gw.detail
        ok = ok and len(models) == 1 and len(ruptures) == 1 and None not in models
        ok = ok and detail.get("authority") == "controller" and not detail.get("watchdog_holding")
        return {
            "ok": ok,
            "answered_seq": int(detail.get("answered_seq", -1)),
            "errors": {n: _errors(s) for n, s in st.items() if s is not None},
            "model_version": next(iter(models)) if len(models) == 1 else None,
            "rupture_version": next(iter(ruptures)) if len(ruptures) == 1 else None,
            "authority": detail.get("authority"),
        }

    def _state(self) -> dict[str, Any]:
        p = self.probe
        st = p.statuses(SERVICES, timeout_s=1.0)
        learner = st.get("learner")
        gw = st.get("gateway")
        ver = st.get("verifier")
        return {
            "model_version": p.model_version(),
            "rupture_version": None if ver is None else ver.rupture_version,
            "rupture_r": None if p.rupture is None else list(p.rupture.r),
            "snapshots": p.snapshots(),
            "samples": None if learner is None else learner.detail.get("n_samples"),
            "authority": None if gw is None else gw.detail.get("authority"),
            "restarts": {n: r.restarts for n, r in self.up.states().items()},
        }

    def _applied(self, source: str) -> int | None:
        gw = self.probe.status_of("gateway", 1.0)
        return None if gw is None else int((gw.detail.get("applied_by") or {}).get(source, 0))

    @staticmethod
    def _lost(before: dict[str, Any], after: dict[str, Any]) -> dict[str, int]:
        snaps_b, snaps_a = before.get("snapshots") or [], after.get("snapshots") or []
        return {
            "snapshots": len(set(snaps_b) - set(snaps_a)),
            "rupture_state": int(
                (after["rupture_version"] or 0) < (before["rupture_version"] or 0)
                or after["rupture_r"] != before["rupture_r"]
            ),
            "samples": max(0, int(before["samples"] or 0) - int(after["samples"] or 0)),
        }

    def _mark(self, t: float, event: str, **detail: Any) -> None:
        self.events.append({"t_wall": t, "event": event, **detail})


def _proc(name: str) -> str:
    return PROCESS.get(name, name)


def _errors(st: Status) -> int:
    errors = st.detail.get("errors") or {}
    return int(sum(errors.values())) if isinstance(errors, dict) else 0
