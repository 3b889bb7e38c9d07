"""The chaos experiment's parts that need the running system: intruder, fuzz, hostile, load.

Each takes the launcher (every service, the sim gateway, the secured bus) and the probe, and
returns its part of chaos.json.
"""

from __future__ import annotations

import time
from collections import Counter
from typing import Any

import numpy as np
import zenoh

from bus.zconfig import build_config
from experiments.chaos import fuzz
from experiments.chaos.hostile import run_hostile
from experiments.chaos.probe import ChaosProbe
from robot.rupture import new_breaks
from schemas import keys
from schemas._base import BusMessage
from schemas.codec import encode, encoding_for
from schemas.messages import (
    AnomalyReport,
    AuthorityRequest,
    DetectorState,
    DetectorStateRequest,
    JointTarget,
    KeptRuptureRequest,
    LatchedSpec,
    LatestModelRequest,
    LearnerSamples,
    LearnerSamplesRequest,
    LengthCommand,
    MaintenanceRequest,
    RestoreRequest,
    RuptureState,
    SetOffsetRequest,
    SimEffectRequest,
    SimRepairRequest,
    SimRuptureRequest,
    SnapshotListRequest,
    SnapshotRequest,
    Status,
    VerifyRequest,
)


def _applied(probe: ChaosProbe) -> dict[str, int]:
    gw = probe.status_of("gateway", 2.0)
    return {} if gw is None else dict(gw.detail.get("applied_by") or {})


def _delta(a: dict[str, int], b: dict[str, int]) -> dict[str, int]:
    return {k: v - a.get(k, 0) for k, v in b.items() if v != a.get(k, 0)}


# --- intruder --------------------------------------------------------------------------------
def intruder(up: Any, probe: ChaosProbe, n: int = 200) -> dict[str, Any]:
    """No credentials: no connection. The read-only identity's commands and the controller's
    rupture state are dropped by the router (the controller stopped meanwhile)."""
    robot = probe.robot
    try:
        s = zenoh.open(build_config(connect=[up.endpoint], overrides={"connect/timeout_ms": 1500}))
        s.close()  # type: ignore[no-untyped-call]
        unauth = "connected"
    except zenoh.ZError:
        unauth = "refused"
    frame = probe.last_frame()
    assert frame is not None
    up.kill("controller")
    try:
        time.sleep(0.5)
        before = _applied(probe)
        rupture_v = probe.status_of("verifier").rupture_version  # type: ignore[union-attr]
        denied = 0
        with up.session() as ro, up.session("controller") as ctl:
            for i in range(n):
                f = probe.last_frame() or frame
                cmd = LengthCommand(seq=i + 1, answers_seq=f.seq, t_ns=f.t_ns,
                                    l_ref_mm=list(f.length_mm), source="controller")  # fmt: skip
                ro.put(keys.command(robot), encode(cmd),
                       encoding=zenoh.Encoding(encoding_for(LengthCommand)))  # fmt: skip
                denied += 1
                time.sleep(0.005)
            m = len(frame.length_mm)
            fake = RuptureState.model_validate({
                "version": (rupture_v or 0) + 7, "t_ns": frame.t_ns, "r": [1] * (m - 1) + [0],
                "states": ["intact"] * (m - 1) + ["a"], "offsets_mm": [0.0] * m,
            })  # fmt: skip
            for _ in range(10):
                ctl.put(keys.rupture(robot), encode(fake),
                        encoding=zenoh.Encoding(encoding_for(RuptureState)))  # fmt: skip
                denied += 1
            time.sleep(1.0)
        after = _applied(probe)
        versions = {n: s.rupture_version for n, s in probe.statuses().items() if s is not None}
    finally:
        up.restart("controller")
    return {
        "unauthenticated_connect": unauth,
        "denied_puts": denied,
        "actuations": sum(_delta(before, after).values()),
        "rupture_state_taken": sum(1 for v in versions.values() if v != rupture_v),
    }


# --- fuzz ------------------------------------------------------------------------------------
def _templates(probe: ChaosProbe) -> dict[str, BusMessage]:
    spec = probe.spec
    assert spec is not None
    f = probe.last_frame()
    assert f is not None and probe.model is not None
    D, M = spec.D, spec.M
    old = f.model_copy(update={"seq": max(0, f.seq - 5000), "t_ns": max(1, f.t_ns - 10**10)})
    state = probe.rupture or RuptureState(version=0, t_ns=1, r=[1] * M, states=["intact"] * M,
                                          offsets_mm=[0.0] * M)  # fmt: skip
    return {
        "sensors": old,
        "target": JointTarget(seq=1, t_ns=1, theta_ref_rad=[0.1] * D),
        "command": LengthCommand(
            seq=1, answers_seq=0, t_ns=1, l_ref_mm=[0.0] * M, source="controller"
        ),  # fmt: skip
        "anomaly": AnomalyReport(answers_seq=0, t_ns=1, d=[1.0] * M, flagged=[], threshold=30.0),
        "rupture": state.model_copy(update={"version": 0}),
        "model": probe.model.model_copy(update={"version": 1}),
        "detector": DetectorState(
            t_ns=1, model_version=1, tension_n=[[15.0] * M], length_mm=[[0.0] * M]
        ),  # fmt: skip
        "samples": LearnerSamples(
            t_ns=1,
            model_version=1,
            theta_rad=[[0.1] * D],
            tension_n=[[15.0] * M],
            length_mm=[[0.0] * M],
        ),  # fmt: skip
        "spec": LatchedSpec(spec=spec),
        "gateway/authority": AuthorityRequest(source="verifier", take=True),
        "gateway/set_offset": SetOffsetRequest(muscle=1, l_mm=0.0),
        "gateway/sim_rupture": SimRuptureRequest(muscle=1, kind="a"),
        "gateway/sim_repair": SimRepairRequest(muscle=1),
        "gateway/sim_effect": SimEffectRequest(name="friction"),
        "model_store/latest": LatestModelRequest(),
        "model_store/rupture": KeptRuptureRequest(),
        "model_store/detector_state": DetectorStateRequest(),
        "model_store/learner_samples": LearnerSamplesRequest(),
        "model_store/list": SnapshotListRequest(),
        "model_store/restore": RestoreRequest(),
        "model_store/snapshot": SnapshotRequest(),
        "learner/load_model": probe.model.model_copy(update={"version": 1}),
        "verifier/verify": VerifyRequest(muscles=[1]),
        "verifier/maintenance": MaintenanceRequest(hold=True, reason="fuzz"),
        "verifier/repaired": RestoreRequest(repaired_muscles=[1]),
    }


def _rejects(statuses: dict[str, Status | None]) -> dict[str, Counter[str]]:
    return {n: Counter(s.rejects) for n, s in statuses.items() if s is not None}


def run_fuzz(
    up: Any,
    probe: ChaosProbe,
    n: int,
    seed: int = 0,
    only: tuple[str, ...] | None = None,
    on_key: Any = lambda *_: None,
    echo: Any = lambda *_: None,
) -> dict[str, Any]:
    """``n`` payloads per key from its allowed identity and ``n`` from the read-only one.

    ``only`` picks keys (``fuzz.KEY_NAMES``; a long run can go on where one stopped);
    ``on_key(name, result)`` gets each key's result as soon as it is in (the caller saves it)
    and ``echo`` a line per key."""
    import random

    spec = probe.spec
    assert spec is not None
    templates = _templates(probe)
    out: dict[str, Any] = {}
    names = [k for k in fuzz.KEY_NAMES if only is None or k in only]
    before_st = probe.settled_statuses()
    with up.session() as ro:
        for k_name, name in enumerate(names):
            t_key = time.monotonic()
            topic = name in fuzz.TOPIC_KEYS
            cls, identity = fuzz.TOPIC_KEYS[name] if topic else fuzz.REQUEST_KEYS[name]
            key = keys.topic(probe.robot, name) if topic else fuzz.request_key(probe.robot, name)
            # one stream per key, so a key's payloads do not depend on which keys ran before
            rng = random.Random(f"{seed}/{name}")
            gen = fuzz.Payloads(cls, templates.get(name), spec, rng, key)
            stopped = name == "command"
            if stopped:
                up.kill("controller")
                time.sleep(0.3)
                before_st = probe.settled_statuses(without=("controller",))
            restarts0 = {k: r.restarts for k, r in up.states().items()}
            before_app = _applied(probe)
            replies, gen_s = 0, 0.0
            with up.session(identity) as allowed:
                # made and sent a chunk at a time: 10^5 model-sized payloads would not fit in
                # memory; each chunk goes out from the allowed identity, then the read-only one
                for start in range(0, n, fuzz.CHUNK):
                    t_gen = time.monotonic()
                    items = [gen.make(i) for i in range(start, min(n, start + fuzz.CHUNK))]
                    gen_s += time.monotonic() - t_gen
                    for session, who in ((allowed, identity), (ro, "inspect")):
                        if topic:
                            fuzz.send_topic(session, key, items)
                        else:
                            replies += fuzz.send_requests(session, key, items, fuzz.may(who, name))
            after_st = probe.settled_statuses(without=("controller",) if stopped else ())
            after_app = _applied(probe)
            restarts = {k: r.restarts - restarts0.get(k, 0) for k, r in up.states().items()}
            running = up.running()
            if stopped:
                up.restart("controller")
            applied = _delta(before_app, after_app)
            others = sum(v for k, v in applied.items() if k not in ("controller", "verifier"))
            actuations = sum(applied.values()) if stopped else others
            rb = _reason_delta(_rejects(before_st), _rejects(after_st))
            chunk = name.rsplit("/", 1)[-1]
            out[name] = {
                "payloads": n,
                "payloads_unauthorised": n,
                "identity": identity,
                "identity_allowed": fuzz.may(identity, name),
                "kinds": dict(gen.kinds),
                "crashes": sum(restarts.values())
                + sum(1 for k, alive in running.items() if not alive and k != "controller"),
                "actuations": actuations,
                "rejects_by_reason": {k: v for k, v in rb.items() if _reason_of(k) == chunk},
                "rejects_elsewhere": {k: v for k, v in rb.items() if _reason_of(k) != chunk},
                "ignored": _ignored_delta(before_st, after_st),
                "dropped_by_queues": _dropped_delta(before_st, after_st),
                "replies": None if topic else replies,
                "generate_s": round(gen_s, 1),
                "wall_s": round(time.monotonic() - t_key, 1),
            }
            r = out[name]
            on_key(name, r)
            counted = sum(r["rejects_by_reason"].values())
            echo(f"  fuzz {k_name + 1}/{len(names)} {name}: {2 * n} payloads in {r['wall_s']} s "
                 f"({r['generate_s']} s making them), {counted} rejects counted, "
                 f"{r['crashes']} crashes, {r['actuations']} actuations")  # fmt: skip
            if stopped:
                after_st = probe.settled_statuses()
            before_st = after_st
    return {"keys": out}


def _dropped_delta(a: dict[str, Status | None], b: dict[str, Status | None]) -> dict[str, int]:
    """Per service, the messages its bounded queues dropped meanwhile (never decoded, never
    acted on: a request queue full, or sensor frames a ring channel skipped)."""
    out: dict[str, int] = {}
    for name, st in b.items():
        pre = a.get(name)
        v = int((st.detail.get("dropped") if st is not None else 0) or 0)
        v0 = int((pre.detail.get("dropped") if pre is not None else 0) or 0)
        if v > v0:
            out[name] = v - v0
    return out


def _reason_of(service_reason: str) -> str:
    """``controller/sensors:msgpack`` -> ``sensors``."""
    return service_reason.split("/", 1)[-1].split(":", 1)[0]


def _reason_delta(a: dict[str, Counter[str]], b: dict[str, Counter[str]]) -> dict[str, int]:
    total: Counter[str] = Counter()
    for name, after in b.items():
        before = a.get(name, Counter())
        for reason, v in after.items():
            d = v - before.get(reason, 0)
            if d > 0:
                total[f"{name}/{reason}"] += d
    return dict(sorted(total.items()))


def _ignored_delta(a: dict[str, Status | None], b: dict[str, Status | None]) -> dict[str, int]:
    out: dict[str, int] = {}
    for name, st in b.items():
        pre = a.get(name)
        for k in ("stale_model", "stale_rupture"):
            v = int((st.detail.get(k) if st is not None else 0) or 0)
            v0 = int((pre.detail.get(k) if pre is not None else 0) or 0)
            if v > v0:
                out[f"{name}/{k}"] = v - v0
    return out


# --- hostile ---------------------------------------------------------------------------------
def hostile(up: Any, probe: ChaosProbe, seconds: float) -> dict[str, Any]:
    """Extreme commands from the controller identity; the limits on every step: the twin's
    true lengths and tensions in every frame (the probe) and the command the twin holds, range
    and rate (the gateway's monitor of its twin)."""
    assert probe.limits is not None and probe.spec is not None
    up.kill("controller")
    try:
        time.sleep(0.5)
        n0, v0 = probe.limits.checked, len(probe.limits.violations)
        gw0, ver0 = probe.status_of("gateway", 2.0), probe.status_of("verifier", 2.0)
        r0 = len(probe.ruptures)
        base = probe.ruptures[-1] if probe.ruptures else None
        with up.session("controller") as ctl:
            sent = run_hostile(ctl, probe.spec, seconds)
        time.sleep(0.3)
        gw1, ver1 = probe.status_of("gateway", 2.0), probe.status_of("verifier", 2.0)
        states = probe.ruptures[r0:]
        n1, v1 = probe.limits.checked, len(probe.limits.violations)
    finally:
        up.restart("controller")
    d0 = {} if gw0 is None else gw0.detail
    d1 = {} if gw1 is None else gw1.detail
    clips = {k: int(v) - int((d0.get("clips") or {}).get(k, 0))
             for k, v in (d1.get("clips") or {}).items()}  # fmt: skip
    t0, t1 = d0.get("truth") or {}, d1.get("truth") or {}
    twin = {k: int(v) - int((t0.get("violations") or {}).get(k, 0))
            for k, v in (t1.get("violations") or {}).items()}  # fmt: skip
    frames = probe.limits.violations[v0:v1]
    c0 = {} if ver0 is None else ver0.detail
    c1 = {} if ver1 is None else ver1.detail
    verdicts = {v: int(c1.get(f"verdict_{v}", 0)) - int(c0.get(f"verdict_{v}", 0)) for v in "abc"}
    # no muscle breaks meanwhile: a state that breaks one (a) or (b) is a false one
    false_states = [st.version for st in states if new_breaks(base, st)]
    return {
        "verdicts": verdicts,
        "rupture_states_published": len(states),
        "false_rupture_states": false_states,
        "all_ruptured_refused": int(c1.get("all_ruptured_refused", 0))
        - int(c0.get("all_ruptured_refused", 0)),
        "steps": n1 - n0,
        "twin_steps": int(t1.get("steps", 0)) - int(t0.get("steps", 0)),
        "limit_violations": (v1 - v0) + sum(twin.values()),
        "frame_violations": v1 - v0,
        "twin_violations": twin,
        "violations": frames[:10],
        "commands": sent["commands"],
        "clips": clips,
        "worst_frames": dict(probe.limits.worst),
        "worst_twin": t1.get("worst"),
        "limits": {"length_mm": [probe.limits.lo_mm, probe.limits.hi_mm],
                   "step_mm": probe.limits.step_mm, "tension_n": probe.limits.f_max_n},
    }  # fmt: skip


# --- load ------------------------------------------------------------------------------------
def load_run(probe: ChaosProbe, minutes: float) -> dict[str, Any]:
    """``minutes`` of real time (the caller runs the hog); the probe times every frame."""
    assert probe.limits is not None
    v0 = len(probe.limits.violations)
    r0 = len(probe.ruptures)
    probe.start_timing()
    time.sleep(60.0 * minutes)
    tm = probe.stop_timing()
    lat = np.asarray(tm.latencies_ms) if tm.latencies_ms else np.asarray([np.nan])
    verdicts = [s for s in probe.ruptures[r0:] if any(x in ("a", "b") for x in s.states)]
    return {
        "minutes": minutes,
        "frames": tm.frames,
        "answered": len(tm.latencies_ms),
        "deadline_misses": tm.misses,
        "p50_ms": round(float(np.nanpercentile(lat, 50)), 2),
        "p99_ms": round(float(np.nanpercentile(lat, 99)), 2),
        "max_ms": round(float(np.nanmax(lat)), 2),
        "unsafe_actuations": len(probe.limits.violations) - v0,
        "false_verdicts": len(verdicts),
    }
