"""The gateway process: a plant behind arbitration, on the bus.

It serves the robot description latched on ``rmae/<robot>/spec``, publishes one ``SensorFrame``
per control period on ``sensors``, applies ``command`` messages through the arbiter (authority,
limits, watchdog) and answers requests under ``svc/gateway/``: ``authority``, ``set_offset`` and,
for simulated backends only, ``sim_rupture``, ``sim_repair``, ``sim_effect``.

Lock-step mode: after publishing frame k the plant advances only when the authority's command
answering k has arrived, or ``step_timeout_s`` has passed. Real-time mode follows the wall clock.
"""

from __future__ import annotations

import logging
import threading
import time
from typing import Any

import zenoh

from bus import CoreService
from bus.worker import Worker
from hw_gateway.core import GatewayCore
from hw_gateway.safety import Arbiter
from hw_gateway.settings import GatewaySettings
from schemas import keys
from schemas.messages import (
    AuthorityRequest,
    LatchedSpec,
    LengthCommand,
    Reply,
    ReplyCode,
    SensorFrame,
    SetOffsetRequest,
    SimEffectRequest,
    SimRepairRequest,
    SimRuptureRequest,
)
from schemas.robot import RobotSpec
from schemas.robots import load_robot

log = logging.getLogger("hw_gateway")


class GatewayService(CoreService[GatewaySettings, GatewayCore]):
    name = "gateway"
    settings_class = GatewaySettings
    spec_from_bus = False  # the gateway is where the spec comes from
    follows = ("rupture",)  # for the status only: the rupture-state version it has seen

    def __init__(self, settings: GatewaySettings, **kw: Any) -> None:
        super().__init__(settings, **kw)
        spec = load_robot(settings.robot)
        self.set_spec(spec)
        plant = settings.backend.build(spec)
        arbiter = Arbiter.for_control(spec.control, settings.watchdog_timeout_s)
        source = "sim" if settings.backend.kind in ("sim", "mirror") else "hw"
        # built before the session opens: the plant is configured from the settings alone
        self.gw = GatewayCore(spec, plant, arbiter, source=source)  # type: ignore[arg-type]
        self.core = self.gw
        self._answered = threading.Event()
        self.loop_error: str | None = None

    # --- setup ---------------------------------------------------------------------------------
    def build_core(self, spec: RobotSpec) -> GatewayCore:
        self.gw.start()
        return self.gw

    def bind(self) -> None:
        r = self.robot
        self.output(keys.spec(r), LatchedSpec, latched=True)
        self.emit(LatchedSpec(spec=self.gw.spec))
        self.output(keys.sensors(r), SensorFrame)
        self.subscribe(keys.command(r), LengthCommand, self.on_command)
        self.serve("authority", AuthorityRequest, self.on_authority)
        self.serve("set_offset", SetOffsetRequest, self.on_set_offset)
        # a holder that leaves the bus (a verifier killed mid-test) hands authority back
        left = self._track(Worker("gateway/left", self.on_left, self.counters, capacity=64))
        self._track(
            self._session.liveliness().declare_subscriber(
                keys.alive_all(r),
                lambda s: left.put(s) if s.kind == zenoh.SampleKind.DELETE else None,
            )
        )
        if self.gw.sim_controls() is not None:
            self.serve("sim_rupture", SimRuptureRequest, self.on_sim_rupture)
            self.serve("sim_repair", SimRepairRequest, self.on_sim_repair)
            self.serve("sim_effect", SimEffectRequest, self.on_sim_effect)

    def teardown(self) -> None:
        self.gw.stop()

    def status_detail(self) -> dict[str, Any]:
        return {
            **self.gw.status(),
            "lockstep": self.settings.lockstep,
            "backend": self.settings.backend.kind,
            "loop_error": self.loop_error,
        }

    # --- handlers (worker threads) -------------------------------------------------------------
    def on_command(self, cmd: LengthCommand) -> None:
        d = self.gw.on_command(cmd)
        if d.refused is not None:
            n = self.counters.reject(f"command:{d.refused.value}")
            if n <= 3 or n % 100 == 0:
                log.warning("command from %s refused: %s (#%d)", cmd.source, d.refused.value, n)
        elif self.gw.answered():
            self._answered.set()

    def on_left(self, sample: zenoh.Sample) -> None:
        name = str(sample.key_expr).rsplit("/", 1)[-1]
        self.gw.holder_left(name)

    def on_authority(self, req: AuthorityRequest) -> Reply:
        ok, holder = self.gw.take_authority(req.source, req.take)
        if ok:
            return Reply(ok=True, detail={"holder": holder})
        return Reply.fail(ReplyCode.REFUSED, f"authority is held by {holder}", holder=holder)

    def on_set_offset(self, req: SetOffsetRequest) -> Reply:
        return self._reply(self.gw.set_offset(req.muscle, req.l_mm))

    def on_sim_rupture(self, req: SimRuptureRequest) -> Reply:
        sim = self.gw.sim_controls()
        assert sim is not None
        with self.gw.lock:
            res = sim.inject_rupture(req.muscle, req.kind, offset_mm=req.offset_mm)
        log.info("sim: rupture (%s) of #%d: %s", req.kind, req.muscle, res.code.value)
        return self._reply(res, t_s=self.gw.t_s)

    def on_sim_repair(self, req: SimRepairRequest) -> Reply:
        sim = self.gw.sim_controls()
        assert sim is not None
        with self.gw.lock:
            res = sim.repair(req.muscle)
        return self._reply(res, t_s=self.gw.t_s)

    def on_sim_effect(self, req: SimEffectRequest) -> Reply:
        sim = self.gw.sim_controls()
        assert sim is not None
        with self.gw.lock:
            res = sim.set_effect(req.name, dict(req.params), enable=req.enable)
        return self._reply(res)

    @staticmethod
    def _reply(res: Any, **detail: Any) -> Reply:
        if res.ok:
            return Reply(ok=True, detail=detail)
        return Reply.fail(ReplyCode.REFUSED, f"{res.code.value}: {res.reason}", **detail)

    # --- the loop ------------------------------------------------------------------------------
    def serve_forever(self) -> None:
        try:
            self.loop()
        except Exception as exc:
            self.loop_error = repr(exc)
            raise

    def loop(self, max_frames: int | None = None) -> None:
        """Publish, wait (answer or clock), step; until stopped or ``duration_s``/``max_frames``."""
        s = self.settings
        period = self.gw.plant.period_s
        rate = s.rate_hz or 1.0 / period
        next_tick = time.monotonic()
        n = 0
        while not self.stop_event.is_set():
            self._answered.clear()
            self.emit(self.gw.frame())
            if s.lockstep:
                deadline = time.monotonic() + s.step_timeout_s
                while not self._answered.wait(0.005):
                    if self.stop_event.is_set() or time.monotonic() >= deadline:
                        break
            else:
                next_tick += 1.0 / rate
                self.stop_event.wait(max(0.0, next_tick - time.monotonic()))
            self.gw.step()
            n += 1
            if max_frames is not None and n >= max_frames:
                return
            if s.duration_s is not None and self.gw.t_s >= s.duration_s:
                return
