"""One valid example of every bus message, for the schemas tests (unique module name on purpose)."""

from __future__ import annotations

from schemas import messages as m
from schemas.robot import RobotSpec


def examples(spec: RobotSpec) -> list[m.BusMessage]:
    """One valid instance of every bus message for ``spec``."""
    D, M = spec.D, spec.M
    blob = bytes(range(256)) * 3
    info = m.SnapshotInfo(
        snapshot_id="s1",
        model_version=3,
        t_ns=10,
        reason="rupture a #2",
        r=[1] * M,
        sha256=m.ModelUpdate.digest(blob),
    )
    return [
        m.SensorFrame(
            robot=spec.name,
            seq=7,
            t_ns=70_000_000,
            theta_rad=[0.1] * D,
            tension_n=[10.0 + i for i in range(M)],
            length_mm=[100.0] * M,
            source="sim",
        ),
        m.SensorFrame(
            robot=spec.name,
            seq=8,
            t_ns=1,
            theta_rad=None,
            tension_n=[0.0] * M,
            length_mm=[-3.5] * M,
            source="hw",
        ),
        m.JointTarget(seq=1, t_ns=2, theta_ref_rad=[0.2] * D, tau_ref_nm=[0.5] * D),
        m.JointTarget(seq=1, t_ns=2, theta_ref_rad=[-0.2] * D, source="user"),
        m.LengthCommand(seq=3, answers_seq=7, t_ns=4, l_ref_mm=[120.0] * M, source="controller"),
        m.Estimate(answers_seq=7, t_ns=4, theta_est_rad=[0.11] * D, method="A_prime"),
        m.AnomalyReport(answers_seq=7, t_ns=4, d=[0.1] * M, flagged=[M], threshold=2.5),
        m.RuptureState.all_intact(spec),
        m.RuptureState(
            version=2,
            t_ns=9,
            r=[1] + [0] + [1] * (M - 2),
            states=["intact", "a"] + ["c"] * (M - 2),
            offsets_mm=[0.0] * M,
            reason="pull test",
        ),
        m.ModelUpdate(
            version=1,
            t_ns=5,
            robot=spec.name,
            D=D,
            M=M,
            r=[1] * M,
            origin="initial",
            blob=blob,
            sha256=m.ModelUpdate.digest(blob),
        ),
        m.LatchedSpec(t_ns=0, spec=spec),
        m.Status(
            service="controller",
            msgs_in=5,
            msgs_out=4,
            rejects={"shape": 1},
            last_seq=7,
            model_version=1,
            rupture_version=0,
            detail={"progress": 0.5, "phase": "train"},
        ),
        m.Status(service="x"),
        m.Reply(ok=True, detail={"n": 1}),
        m.Reply(ok=False, error="no such snapshot"),
        m.SnapshotRequest(reason="manual"),
        info,
        m.SnapshotList(snapshots=[info, info]),
        m.RestoreRequest(snapshot_id="s1", repaired_muscles=[2]),
        m.RestoreRequest(),
        m.VerifyRequest(muscles=[1, M]),
        m.SetOffsetRequest(muscle=2, l_mm=33.0),
        m.AuthorityRequest(source="verifier", take=True),
        m.SimRuptureRequest(muscle=2, kind="b", offset_mm=40.0),
        m.SimRepairRequest(muscle=2),
        m.SimEffectRequest(name="routing_friction", params={"muscle": 2, "f_n": 3.5}, enable=True),
        m.MaintenanceRequest(hold=True, reason="replacing #2"),
        # appended, so that the indices above stay what the tests name
        m.Reply.fail(m.ReplyCode.NOT_FOUND, "no such snapshot", snapshot_id="s9"),
        m.LatestModelRequest(),
        m.KeptRuptureRequest(),
        m.SnapshotListRequest(),
        m.DetectorStateRequest(),
        m.DetectorState(
            t_ns=5,
            model_version=3,
            rupture_version=0,
            tension_n=[[15.0] * M, [16.0] * M],
            length_mm=[[1.0] * M, [2.0] * M],
        ),  # fmt: skip
        m.LearnerSamplesRequest(),
        m.LearnerSamples(
            t_ns=5,
            model_version=3,
            rupture_version=0,
            theta_rad=[[0.1] * D, [0.2] * D],
            tension_n=[[15.0] * M, [16.0] * M],
            length_mm=[[1.0] * M, [2.0] * M],
        ),  # fmt: skip
        m.AnomalyReport(
            answers_seq=4,
            t_ns=1,
            d=[0.0] * M,
            flagged=[2],
            threshold=30.0,
            guard=[2],
            suspect=[2],
            model_ready=False,
        ),  # fmt: skip
    ]
