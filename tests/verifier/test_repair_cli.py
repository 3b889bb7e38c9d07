"""`rmae repair` against a verifier alone on a loopback router: a missing step stops it cleanly."""

from __future__ import annotations

from typer.testing import CliRunner

from bus import request
from cli.main import app
from schemas import keys
from schemas.messages import MaintenanceRequest, Reply
from schemas.robots import load_robot
from services.verifier.service import VerifierService, VerifierSettings
from tests.system.busutil import bus, running, serve_spec, wait

SPEC = load_robot("elbow1")


def test_no_verifier_is_a_named_error_and_nothing_else_happens():
    with bus() as (ep, _session):
        res = CliRunner().invoke(app, ["repair", "--muscle", "2", "--sim", "--connect", ep])
    assert res.exit_code != 0
    assert "verifier/maintenance: no answer" in res.output


def test_a_failed_repair_ends_the_maintenance_it_began():
    """No gateway answers sim_repair: the command fails and the verifier is not left on hold."""
    with bus() as (ep, session):
        serve_spec(session, SPEC)
        svc = VerifierService(
            VerifierSettings(robot="elbow1", zenoh_connect=[ep], store_wait_s=0.2)
        )
        with running(svc):
            # its request handlers are declared just after its status: ask until they answer
            off = MaintenanceRequest(hold=False)
            key = keys.svc("elbow1", "verifier", "maintenance")
            assert wait(lambda: request(session, key, off, Reply, timeout_s=0.5).ok, 20.0)
            res = CliRunner().invoke(app, ["repair", "--muscle", "2", "--sim", "--connect", ep])
            assert res.exit_code != 0
            assert "maintenance on" in res.output and "gateway/sim_repair: no answer" in res.output
            assert svc.core.hold_reason is None
            assert svc.core.counts["alarms_held"] == 0
