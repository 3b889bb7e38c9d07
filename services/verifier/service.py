"""The verifier process: on an anomaly, the pull test under command authority → ``rupture``.

It is the single writer of the latched ``rupture`` key. At start it adopts the state the
model-store kept (so a restart does not forget a rupture), else all intact (version 0).

The pull test needs the sensor frames and the controller's latest command (the lengths the other
muscles hold), but only while a verification runs: ``sensors`` and ``command`` are subscribed when
one starts and undeclared when it ends, so an idle verifier costs nothing per frame beyond the
anomaly report. A verification begins from fresh data: it waits up to ``fresh_wait_s`` for the
first frame after subscribing (and, within the same time, for the controller's next command),
and without a frame it is abandoned before authority is asked for (``NoFreshDataError``; the
manual request is answered ``ok=False``). Malformed payloads on those two keys are therefore
rejected and counted only while subscribed (``detail.watching`` names the keys subscribed now).
While idle the plant time of the events is the anomaly reports'.
"""

from __future__ import annotations

import logging
import threading
import time
from typing import Any

from pydantic import Field

from bus import Inbox, RequestError, ServiceBase, ServiceSettings, service_config
from bus.model_codec import SPEC_WAIT_S, follow, wait_spec
from rmae.model import RmaeModel
from schemas import keys
from schemas.messages import (
    AnomalyReport,
    AuthorityRequest,
    LengthCommand,
    MaintenanceRequest,
    Reply,
    RestoreRequest,
    RuptureState,
    SensorFrame,
    SetOffsetRequest,
    SnapshotRequest,
    VerifyRequest,
)
from services.verifier.core import Action, VerifierCore

log = logging.getLogger("services.verifier")


class VerifierSettings(ServiceSettings):
    model_config = service_config("verifier")
    store_wait_s: float = 2.0
    fresh_wait_s: float = Field(
        1.0, gt=0.0, description="wait for the first frame (and command) of a verification [s]"
    )
    backup_ratio: float = Field(
        0.5,
        gt=0.0,
        le=1.0,
        description="muscles with d_j over this fraction of C at the alarm are tested after the "
        "flagged ones until one reads (a) or (b)",
    )
    wind_in_frames: int = Field(
        300,
        ge=0,
        description="frames to wait at most, holding the commands, for a flagged muscle's "
        "length to stop moving before its pull (a slack wire winding in shows no tension); "
        "0 pulls at once, as the paper does",
    )


class NoFreshDataError(RuntimeError):
    """No sensor frame arrived within ``fresh_wait_s`` of subscribing: no pull test is started."""


class VerifierService(ServiceBase):
    name = "verifier"

    def __init__(self, settings: VerifierSettings, **kw: Any) -> None:
        super().__init__(settings, **kw)
        self.vs = settings
        self.lock = threading.Lock()
        self.core: VerifierCore | None = None
        self.events: list[dict[str, Any]] = []
        # the per-frame keys, subscribed only while a verification runs
        self._watch_lock = threading.Lock()
        self._watched: list[Inbox[Any]] = []
        self._fresh_frame = threading.Event()
        self._fresh_command = threading.Event()

    def setup(self) -> None:
        spec = wait_spec(self, SPEC_WAIT_S)
        self.core = VerifierCore.for_spec(
            spec, backup_ratio=self.vs.backup_ratio, wind_in_frames=self.vs.wind_in_frames
        )
        r = self.robot
        self.state_out = self.latched(keys.rupture(r), RuptureState)
        self.cmd_out = self.publisher(keys.command(r), LengthCommand)
        self._adopt_kept_state()
        follow(self, self.on_model, None)
        self.subscribe(keys.anomaly(r), AnomalyReport, self.on_anomaly, capacity=512)
        self.serve("verify", VerifyRequest, self.on_verify)
        self.serve("repaired", RestoreRequest, self.on_repaired)
        self.serve("maintenance", MaintenanceRequest, self.on_maintenance)

    def _adopt_kept_state(self) -> None:
        assert self.core is not None
        end = time.monotonic() + self.vs.store_wait_s
        while time.monotonic() < end and not self.stop_event.is_set():
            try:
                kept = self.request(
                    "model_store",
                    "rupture",
                    SnapshotRequest(reason="rupture"),
                    RuptureState,
                    timeout_s=0.5,
                )
                self.core.on_rupture(kept)
                break
            except RequestError as exc:
                if "no rupture state" in str(exc):
                    break
                time.sleep(0.1)
        self._publish(self.core.state)

    def _publish(self, state: RuptureState) -> None:
        self.state_out.put(state)
        self.rupture_version = state.version
        log.info("rupture state v%d: %s (%s)", state.version, state.states, state.reason)

    # --- handlers ------------------------------------------------------------------------------
    def on_model(self, model: RmaeModel) -> None:
        with self.lock:
            assert self.core is not None
            self.core.model = model

    def on_command(self, cmd: LengthCommand) -> None:
        with self.lock:
            assert self.core is not None
            self.core.on_command(cmd)
        if cmd.source == "controller":
            self._fresh_command.set()

    def on_anomaly(self, report: AnomalyReport) -> None:
        if not self._watched:
            self._last_t_ns = report.t_ns  # while frames are not followed, plant time is this
        if not report.flagged:
            return
        with self.lock:
            assert self.core is not None
            actions = self.core.on_anomaly(report, report.t_ns * 1e-9)
        self._do(actions)

    def on_verify(self, req: VerifyRequest) -> Reply:
        with self.lock:
            assert self.core is not None
            actions = self.core.start(list(req.muscles), "manual request")
        if not actions:
            return Reply(ok=False, error="a verification is already running")
        abandoned = self._do(actions)
        if abandoned is not None:
            return Reply(ok=False, error=abandoned)
        return Reply(ok=True, detail={"muscles": list(req.muscles)})

    def on_maintenance(self, req: MaintenanceRequest) -> Reply:
        with self.lock:
            assert self.core is not None
            ok = self.core.hold(req.hold, req.reason)
        if not ok:
            return Reply(ok=False, error="a verification is running")
        self._event("maintenance_started" if req.hold else "maintenance_ended", reason=req.reason)
        log.info("maintenance %s (%s)", "on" if req.hold else "off", req.reason)
        return Reply(ok=True, detail={"holding": req.hold})

    def on_repaired(self, req: RestoreRequest) -> Reply:
        with self.lock:
            assert self.core is not None
            state = self.core.repaired(list(req.repaired_muscles), self._t_ns())
        if state is None:
            return Reply(ok=False, error="a verification is running")
        self._publish(state)
        return Reply(ok=True, detail={"rupture_version": state.version})

    def on_frame(self, frame: SensorFrame) -> None:
        with self.lock:
            assert self.core is not None
            self._last_t_ns = frame.t_ns
            out = self.core.on_frame(frame)
        self._fresh_frame.set()
        if out.command is not None:
            self.cmd_out.put(out.command)
        self._do(out.actions)

    def _event(self, event: str, **detail: Any) -> None:
        """A step of the protocol, kept for the status (plant time of the latest frame)."""
        self.events.append({"t_ns": self._t_ns(), "event": event, "detail": detail})
        del self.events[:-50]

    def _t_ns(self) -> int:
        return int(getattr(self, "_last_t_ns", 0))

    def _do(self, actions: list[Action]) -> str | None:
        """Carries out the core's actions; returns why a verification was abandoned, if it was."""
        abandoned = None
        for a in actions:
            try:
                self._do_one(a)
            except NoFreshDataError as exc:
                abandoned = f"NoFreshDataError: {exc}"
                log.error("verification not started: %s", exc)
                with self.lock:
                    assert self.core is not None
                    self.core.abandon(str(exc))
                self._event("verification_abandoned", error=abandoned)
            except RequestError as exc:
                self.counters.error(f"action:{a.kind}")
                log.error("verifier %s failed: %s", a.kind, exc)
                if a.kind == "take":
                    with self.lock:
                        assert self.core is not None
                        self.core.authority_granted(False)
        self._unwatch_if_idle()
        return abandoned

    def _watch(self) -> None:
        """Subscribes to frames and commands for a verification, then waits for fresh ones.

        Only a controller command seen from now on is the pull test's starting ``l_ref``; without
        one within the wait the core holds the muscles at the measured lengths."""
        assert self.core is not None
        r = self.robot
        with self._watch_lock:
            with self.lock:
                self.core.last_l_ref_mm = None
            self._fresh_frame.clear()
            self._fresh_command.clear()
            if not self._watched:
                self._watched = [
                    self.subscribe(keys.command(r), LengthCommand, self.on_command, capacity=8),
                    self.subscribe(keys.sensors(r), SensorFrame, self.on_frame, capacity=8),
                ]
        end = time.monotonic() + self.vs.fresh_wait_s
        if not self._fresh_frame.wait(self.vs.fresh_wait_s):
            raise NoFreshDataError(
                f"no sensor frame on {keys.sensors(r)} within {self.vs.fresh_wait_s:g} s"
            )
        if not self._fresh_command.wait(max(0.0, end - time.monotonic())):
            log.warning(
                "no controller command within %g s: holding the measured lengths",
                self.vs.fresh_wait_s,
            )

    def _unwatch_if_idle(self) -> None:
        if not self._watched:
            return
        with self._watch_lock:
            with self.lock:
                assert self.core is not None
                idle = not self.core.busy
            if not idle:
                return  # a verification began meanwhile: it keeps the subscriptions
            watched, self._watched = self._watched, []
        for inbox in watched:
            self.unsubscribe(inbox)

    def _do_one(self, a: Action) -> None:
        if a.kind in ("take", "release"):
            take = a.kind == "take"
            if take:
                self._watch()
            reply = self.request(
                "gateway", "authority", AuthorityRequest(source="verifier", take=take), Reply
            )
            if take:
                with self.lock:
                    assert self.core is not None
                    self.core.authority_granted(reply.ok)
            self._event(
                "authority_taken" if take else "authority_released",
                ok=reply.ok,
                holder=reply.detail.get("holder"),
            )
        elif a.kind == "offset":
            assert a.muscle is not None and a.l_mm is not None
            reply = self.request(
                "gateway", "set_offset", SetOffsetRequest(muscle=a.muscle, l_mm=a.l_mm), Reply
            )
            self._event("offset_reinitialised", muscle=a.muscle, l_mm=round(a.l_mm, 2), ok=reply.ok)
            if not reply.ok:
                log.error("offset re-initialisation of #%d refused: %s", a.muscle, reply.error)
        elif a.kind == "publish":
            assert a.state is not None
            self._publish(a.state)

    def status_detail(self) -> dict[str, Any]:
        c = self.core
        if c is None:
            return {}
        return {
            "phase": c.phase,
            # sensors/command rejects are counted only while these are subscribed
            "watching": [inbox.key.rsplit("/", 1)[-1] for inbox in list(self._watched)],
            "maintenance": c.hold_reason,
            "events": list(self.events),
            "verdicts": {str(k): v for k, v in c.verdicts.items()},
            "states": list(c.state.states),
            **dict(c.counts),
        }


def main() -> int:
    settings = VerifierSettings.load()
    logging.basicConfig(level=settings.log_level, format="%(asctime)s %(name)s %(message)s")
    return VerifierService(settings).run()
