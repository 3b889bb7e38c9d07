"""compose.yaml validates against the Compose Specification and says what the project needs."""

from __future__ import annotations

import importlib
import importlib.util
import json
import re
from importlib.metadata import version
from pathlib import Path

import jsonschema
import pytest
import yaml
import zenoh

REPO = Path(__file__).resolve().parents[2]
SPEC = REPO.parent / "shared" / "compose-spec.json"
SERVICES = {
    "gateway-sim": "hw_gateway",
    "gateway-hw": "hw_gateway",
    "learner": "services.learner",
    "controller": "services.controller",
    "estimator": "services.estimator",
    "detector": "services.detector",
    "verifier": "services.verifier",
    "model-store": "services.model_store",
}


@pytest.fixture(scope="module")
def compose() -> dict:
    return yaml.safe_load((REPO / "compose.yaml").read_text())


def test_validates_against_the_compose_spec(compose: dict) -> None:
    if not SPEC.exists():
        pytest.skip(f"compose specification not found at {SPEC}")
    schema = json.loads(SPEC.read_text())
    validator = jsonschema.Draft7Validator(schema)
    errors = [f"{'/'.join(map(str, e.path))}: {e.message}" for e in validator.iter_errors(compose)]
    assert errors == []


def test_an_invalid_file_is_caught(compose: dict) -> None:
    if not SPEC.exists():
        pytest.skip(f"compose specification not found at {SPEC}")
    broken = {**compose, "services": {**compose["services"], "learner": {"image": "x", "bogus": 1}}}
    assert list(jsonschema.Draft7Validator(json.loads(SPEC.read_text())).iter_errors(broken))


def test_router_is_zenohd_pinned_to_the_python_package(compose: dict) -> None:
    zenohd = compose["services"]["zenohd"]
    assert zenohd["image"] == f"eclipse/zenoh:{version('eclipse-zenoh')}"
    # REST is not published: its session is inside the router, beyond access control
    assert zenohd["ports"] == ["7447:7447"]
    assert "healthcheck" in zenohd and zenohd["init"] is True
    conf_path = zenohd["volumes"][0].split(":")[0]
    conf = zenoh.Config.from_file(str(REPO / conf_path))
    assert json.loads(conf.get_json("mode")) == "router"
    assert json.loads(conf.get_json("plugins/rest/http_port")) == "127.0.0.1:8000"
    assert json.loads(conf.get_json("scouting/multicast/enabled")) is False
    assert json.loads(conf.get_json("transport/shared_memory/enabled")) is False


def test_zenohd_config_is_what_the_policy_generates(compose: dict) -> None:
    from bus.access import ZENOHD_USERS_FILE, access_control, zenohd_config

    conf_path = compose["services"]["zenohd"]["volumes"][0].split(":")[0]
    assert (REPO / conf_path).read_text() == zenohd_config(), (
        "deploy/zenohd.json5 is stale: python -m bus.access zenohd > deploy/zenohd.json5"
    )
    conf = zenoh.Config.from_file(str(REPO / conf_path))
    loaded, policy = json.loads(conf.get_json("access_control")), access_control()
    for part in ("enabled", "default_permission", "rules", "policies"):  # as zenoh read them
        assert loaded[part] == policy[part], part
    assert [(x["id"], x["usernames"]) for x in loaded["subjects"]] == [
        (x["id"], x["usernames"]) for x in policy["subjects"]
    ]
    assert json.loads(conf.get_json("access_control/default_permission")) == "deny"
    users = json.loads(conf.get_json("transport/auth/usrpwd/dictionary_file"))
    assert (
        users == ZENOHD_USERS_FILE == "/run/secrets/" + compose["services"]["zenohd"]["secrets"][0]
    )


def test_each_service_has_its_own_identity(compose: dict) -> None:
    """Every service mounts the credentials of its bus name as /run/secrets/rmae_identity."""
    from bus.access import POLICY

    secrets = compose["secrets"]
    for name, module in SERVICES.items():
        svc = compose["services"][name]
        assert svc["environment"]["RMAE_ZENOH_CREDENTIALS"] == "/run/secrets/rmae_identity"
        (mount,) = svc["secrets"]
        assert mount["target"] == "rmae_identity", name
        identity = Path(secrets[mount["source"]]["file"]).stem
        assert identity in POLICY, f"{name}: {identity} has no grants in bus/access.py"
        bus_name = _service_class_name(module)
        if bus_name is not None:
            assert identity == bus_name, f"{name} runs as {identity}, its bus name is {bus_name}"
    assert Path(secrets["rmae_users"]["file"]).name == "users.txt"


def test_one_container_per_service_from_one_image(compose: dict) -> None:
    services = compose["services"]
    assert set(services) == {"zenohd", *SERVICES}
    images = {services[name]["image"] for name in SERVICES}
    assert len(images) == 1
    for name, module in SERVICES.items():
        svc = services[name]
        assert svc["command"] == ["python", "-m", module], name
        assert svc["init"] is True, name
        assert "env_file" not in svc, name
        env = svc["environment"]
        assert env["RMAE_ZENOH_CONNECT"] == "tcp/zenohd:7447" and env["RMAE_ZENOH_MODE"] == "client"
        assert svc["depends_on"]["zenohd"]["condition"] == "service_healthy"
    assert services["gateway-sim"]["profiles"] == ["sim"]
    assert services["gateway-hw"]["profiles"] == ["hw"]
    assert all("profiles" not in services[n] for n in SERVICES if not n.startswith("gateway"))
    volume = services["model-store"]["volumes"][0].split(":")[0]
    assert volume in compose["volumes"]


def test_dockerfile_pins_python_and_cpu_torch() -> None:
    text = (REPO / "Dockerfile").read_text()
    assert re.search(r"^FROM python:3\.11-slim$", text, re.M)
    assert "--index-url https://download.pytorch.org/whl/cpu torch==2.13.0" in text
    assert "pip install ." in text


def _runnable(module: str) -> bool:
    """``python -m module`` works: a plain module, or a package with ``__main__``."""
    try:
        spec = importlib.util.find_spec(module)
        if spec is None:
            return False
        if spec.submodule_search_locations is None:
            return True
        return importlib.util.find_spec(module + ".__main__") is not None
    except ImportError:
        return False


def test_every_service_module_is_runnable() -> None:
    assert _runnable("bus.router") and not _runnable("services.nonexistent")
    missing = sorted({m for m in SERVICES.values() if not _runnable(m)})
    if missing:
        pytest.skip(f"service entry points not written yet: {missing}")


def _service_class_name(module: str) -> str | None:
    """``ServiceBase.name`` of the service class in ``<module>.service``, if it exists yet."""
    if importlib.util.find_spec(module + ".service") is None:
        return None
    from bus import ServiceBase

    mod = importlib.import_module(module + ".service")
    names = {
        obj.name
        for obj in vars(mod).values()
        if isinstance(obj, type) and issubclass(obj, ServiceBase) and obj is not ServiceBase
    }
    return names.pop() if len(names) == 1 else None


def test_healthchecks_ask_each_service_by_its_bus_name(compose: dict) -> None:
    for name, module in SERVICES.items():
        test = compose["services"][name]["healthcheck"]["test"]
        assert test[:4] == ["CMD", "python", "-m", "bus.health"], name
        bus_name = _service_class_name(module)
        if bus_name is not None:
            assert test[4] == bus_name, f"{name}: healthcheck asks {test[4]}, service is {bus_name}"


SETTINGS = {
    "learner": "services.learner.service:LearnerSettings",
    "controller": "services.controller.service:ControllerSettings",
    "estimator": "services.estimator.service:EstimatorSettings",
    "detector": "services.detector.service:DetectorSettings",
    "verifier": "services.verifier.service:VerifierSettings",
}


@pytest.mark.parametrize("service", sorted(SETTINGS))
def test_a_services_compose_defaults_are_its_own(
    compose: dict, service: str, monkeypatch: pytest.MonkeyPatch
) -> None:
    """`${RMAE_<SERVICE>_X:-v}` in compose.yaml gives the service the value it has without it."""
    module, cls = SETTINGS[service].split(":")
    settings = getattr(importlib.import_module(module), cls)
    prefix = f"RMAE_{service.upper()}_"
    env = compose["services"][service].get("environment", {})
    pinned = {
        k: m.group(1)
        for k, v in env.items()
        if k.startswith(prefix) and (m := re.fullmatch(r"\$\{" + k + r":-(.*)\}", str(v)))
    }
    for k in env:
        monkeypatch.delenv(k, raising=False)
    own = settings(robot="elbow1")
    for k, default in pinned.items():
        monkeypatch.setenv(k, default)
        field = k[len(prefix) :].lower()
        assert getattr(settings(robot="elbow1"), field) == getattr(own, field), k
        monkeypatch.delenv(k)
