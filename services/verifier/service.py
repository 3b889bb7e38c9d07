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

``verify`` off (``RMAE_VERIFIER_VERIFY=off``) is the paper's system without verification: an
alarm starts no pull test and a manual request is refused, so r is never sent (the latched state
stays the one adopted at start); the alarms are counted (``alarms_ignored``).
"""

from __future__ import annotations

import logging
import threading
import time
from typing import Any

from pydantic import Field

from bus import CoreService, RequestError, ServiceSettings, service_config
from bus.watch import Feed, Watch
from schemas import keys
from schemas.messages import (
    AnomalyReport,
    AuthorityRequest,
    KeptRuptureRequest,
    LengthCommand,
    MaintenanceRequest,
    Reply,
    ReplyCode,
    RestoreRequest,
    RuptureState,
    SensorFrame,
    SetOffsetRequest,
    VerifyRequest,
)
from schemas.robot import RobotSpec
from services.verifier.core import Step, VerifierCore

log = logging.getLogger("services.verifier")
COMMANDS, FRAMES = 0, 1  # the watch's feeds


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
    verify: bool = Field(
        True,
        description="off: no alarm is verified and r is never sent (the paper's run without "
        "verification)",
    )


class NoFreshDataError(RuntimeError):
    """No sensor frame arrived within ``fresh_wait_s`` of subscribing: no pull test is started."""


class VerifierService(CoreService[VerifierSettings, VerifierCore]):
    name = "verifier"
    settings_class = VerifierSettings
    follows = ("model",)

    def __init__(self, settings: VerifierSettings, **kw: Any) -> None:
        super().__init__(settings, **kw)
        r = self.robot
        # the per-frame keys, subscribed only while a verification runs; only a controller
        # command seen from then on is the pull test's starting l_ref
        self.watch = Watch(
            self,
            [
                Feed(keys.command(r), LengthCommand, self.on_command, fresh=_from_controller),
                Feed(keys.sensors(r), SensorFrame, self.on_frame),
            ],
        )
        self._watch_lock = threading.Lock()

    def build_core(self, spec: RobotSpec) -> VerifierCore:
        s = self.settings
        return VerifierCore.for_spec(
            spec, backup_ratio=s.backup_ratio, wind_in_frames=s.wind_in_frames
        )

    def bind(self) -> None:
        r = self.robot
        self.output(keys.rupture(r), RuptureState, latched=True)
        self.output(keys.command(r), LengthCommand)
        self.call(SetOffsetRequest, "gateway", "set_offset", "on_offset_reply")
        self.call(AuthorityRequest, "gateway", "authority", "on_authority_reply")
        self._routes[AuthorityRequest] = self._authority(self._routes[AuthorityRequest])
        self._adopt_kept_state()
        self.subscribe(keys.anomaly(r), AnomalyReport, self.on_anomaly, capacity=512)
        self.serve("verify", VerifyRequest, self.on_verify)
        self.answer("repaired", RestoreRequest, "on_repaired")
        self.answer("maintenance", MaintenanceRequest, "on_maintenance")

    def _adopt_kept_state(self) -> None:
        assert self.core is not None
        end = time.monotonic() + self.settings.store_wait_s
        while time.monotonic() < end and not self.stop_event.is_set():
            try:
                kept = self.request(
                    "model_store", "rupture", KeptRuptureRequest(), RuptureState, timeout_s=0.5
                )
                self.with_core("adopt", kept)
                break
            except RequestError as exc:
                if exc.code is ReplyCode.NOT_FOUND:
                    break
                time.sleep(0.1)
        self.emit(self.core.state)

    def emit(self, answer: Any) -> None:
        super().emit(answer)
        self._unwatch_if_idle()

    # --- the routes the core's steps take ------------------------------------------------------
    def _authority(self, send: Any) -> Any:
        """Taking authority first follows the frames and waits for a fresh one: without one
        the verification is abandoned before authority is asked for."""

        def route(req: AuthorityRequest) -> None:
            if req.take:
                try:
                    self._watch()
                except NoFreshDataError as exc:
                    self._abandon(exc)
                    raise
            send(req)

        return route

    def _abandon(self, exc: NoFreshDataError) -> None:
        log.error("verification not started: %s", exc)
        with self.lock:
            assert self.core is not None
            self.core.abandon(str(exc))
            self.core.event("verification_abandoned", error=f"NoFreshDataError: {exc}")

    def _run(self, steps: list[Step]) -> str | None:
        """Send the core's steps; returns why the verification was abandoned, if it was."""
        try:
            self.emit(steps)
        except NoFreshDataError as exc:
            self._unwatch_if_idle()
            return f"NoFreshDataError: {exc}"
        return None

    # --- handlers ------------------------------------------------------------------------------
    def on_command(self, cmd: LengthCommand) -> None:
        self.with_core("on_command", cmd)

    def on_anomaly(self, report: AnomalyReport) -> None:
        with self.lock:
            assert self.core is not None
            if not self.watch.watching:
                self.core.t_ns = report.t_ns  # while frames are not followed, plant time is this
            if not self.settings.verify:
                if report.flagged:
                    self.core.counts["alarms_ignored"] += 1
                return
            steps = self.core.on_anomaly(report) if report.flagged else []
        self._run(steps)

    def on_frame(self, frame: SensorFrame) -> None:
        self._run(self.with_core("on_frame", frame))

    def on_verify(self, req: VerifyRequest) -> Reply:
        if not self.settings.verify:
            return Reply.fail(ReplyCode.REFUSED, "verification is off (RMAE_VERIFIER_VERIFY)")
        steps = self.with_core("start", list(req.muscles), "manual request")
        if not steps:
            return Reply.fail(ReplyCode.BUSY, "a verification is already running")
        abandoned = self._run(steps)
        if abandoned is not None:
            return Reply.fail(ReplyCode.NO_DATA, abandoned)
        return Reply(ok=True, detail={"muscles": list(req.muscles)})

    # --- following frames during a verification -----------------------------------------------
    def _watch(self) -> None:
        """Follow frames and commands for a verification, then wait for fresh ones: without a
        frame the verification is abandoned, without a command the core holds the measured
        lengths."""
        wait_s = self.settings.fresh_wait_s
        with self._watch_lock:
            self.with_core("forget_command")
            self.watch.start()
        end = time.monotonic() + wait_s
        if not self.watch.wait_fresh(FRAMES, end):
            raise NoFreshDataError(
                f"no sensor frame on {keys.sensors(self.robot)} within {wait_s:g} s"
            )
        if not self.watch.wait_fresh(COMMANDS, end):
            log.warning("no controller command within %g s: holding the measured lengths", wait_s)

    def _unwatch_if_idle(self) -> None:
        with self._watch_lock:
            if not self.with_core("idle"):
                return  # a verification began meanwhile: it keeps the subscriptions
            self.watch.stop()

    def status_detail(self) -> dict[str, Any]:
        c = self.core
        # sensors/command rejects are counted only while these are subscribed
        if c is None:
            return {}
        return {"watching": self.watch.watching, "verify": self.settings.verify, **c.detail()}


def _from_controller(cmd: LengthCommand) -> bool:
    return cmd.source == "controller"
