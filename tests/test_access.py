"""Zenoh's own access control through --zenoh-config, with the example configs in docker/access:
user/password authentication, an ACL that lets only the operator change anything, and TLS."""

import shutil
import subprocess
import time
from pathlib import Path

import numpy as np
import pytest

from neuroplan.clients import OutcomeTimeout, PlannerClient, PlannerUnavailable

from .support.scenarios import SEED_GOAL as GOAL
from .support.scenarios import SMALL_SPHERE as BALL
from .support.service_proc import free_port, service_output, start_service, stop, wait_alive

pytestmark = pytest.mark.slow  # runs the service (or the demo) as a process

EXAMPLES = Path(__file__).resolve().parent.parent / "docker" / "access"


def _settled_world(c: PlannerClient) -> dict:
    time.sleep(0.5)  # a denied PUT is dropped silently by the ACL: give it time to (not) land
    return c.world()


def test_acl_only_the_operator_changes_the_world(tmp_path):
    port = free_port()
    endpoint = f"tcp/127.0.0.1:{port}"
    proc = start_service(
        tmp_path, port, extra=["--zenoh-config", "service-acl.json5"], cwd=EXAMPLES
    )

    def as_user(name: str) -> PlannerClient:
        config = EXAMPLES / f"client-{name}.json5"
        return PlannerClient(connect=[endpoint], zenoh_config=str(config), timeout=3)

    try:
        wait_alive(proc, endpoint, zenoh_config=str(EXAMPLES / "client-viewer.json5"))
        with as_user("viewer") as viewer:
            before = viewer.world()
            status = viewer.subscribe("status")
            # the ACL drops a viewer's write before the service sees it: no outcome comes
            with pytest.raises(OutcomeTimeout, match="has not said what became of it"):
                viewer.put_obstacle("intruder", BALL)
            viewer.set_world({"intruder": BALL}, wait=False)
            viewer.set_goal(GOAL, wait=False)
            assert _settled_world(viewer) == before  # watched, not changed
            assert viewer.config()["robot"] == "puma560"  # queries are allowed
            # anonymous and wrong-password sessions do not even get a session with the service
            with PlannerClient(connect=[endpoint], timeout=2) as anonymous:
                assert not anonymous.alive(timeout=1.0)
                with pytest.raises(PlannerUnavailable, match="subscribes"):
                    anonymous.put_obstacle("intruder", BALL)
                with pytest.raises(PlannerUnavailable):
                    anonymous.world()
            wrong = tmp_path / "wrong.json5"
            wrong.write_text(
                (EXAMPLES / "client-operator.json5")
                .read_text()
                .replace("change-me-operator", "guess")
            )
            with PlannerClient(connect=[endpoint], zenoh_config=str(wrong), timeout=2) as bad:
                assert not bad.alive(timeout=1.0)
                with pytest.raises(PlannerUnavailable, match="subscribes"):
                    bad.set_goal(GOAL)
            assert _settled_world(viewer) == before
            with as_user("operator") as operator:
                paths = viewer.subscribe("path")
                assert operator.put_obstacle("ball", BALL)["outcome"] == "accepted"
                operator.report_state([0.0, 0.0, 0.0])
                operator.set_goal(GOAL)
                p = paths.wait(lambda m: m["converged"], timeout=60)  # the viewer sees it
                assert np.allclose(p["waypoints"][-1], GOAL)
            after = viewer.world()
            assert after["world_version"] == before["world_version"] + 1
            assert set(after["obstacles"]) == {"ball"}
            status.wait(lambda m: m["obstacles"] == 1, timeout=10)
    finally:
        assert stop(proc) == 0, service_output(proc)


def test_tls_endpoint_with_the_example_configs(tmp_path):
    if shutil.which("openssl") is None:
        pytest.fail("openssl is needed to make the development certificates")
    port = free_port()
    for name in ("service-tls.json5", "client-tls.json5", "make-dev-certs.sh"):
        text = (EXAMPLES / name).read_text().replace("localhost:7447", f"localhost:{port}")
        if name.startswith("client"):  # this process runs elsewhere: an absolute CA path
            text = text.replace('"tls/ca.pem"', f'"{tmp_path}/tls/ca.pem"')
        (tmp_path / name).write_text(text)
    subprocess.run(
        ["sh", str(tmp_path / "make-dev-certs.sh")],
        cwd=tmp_path,
        check=True,
        capture_output=True,
        timeout=60,
    )
    proc = start_service(
        tmp_path, None, extra=["--zenoh-config", "service-tls.json5"], listen=False, cwd=tmp_path
    )
    try:
        tls = f"tls/localhost:{port}"
        wait_alive(proc, tls, zenoh_config=str(tmp_path / "client-tls.json5"))
        with PlannerClient(
            connect=[tls], zenoh_config=str(tmp_path / "client-tls.json5"), timeout=5
        ) as c:
            paths = c.subscribe("path")
            c.report_state([0.0, 0.0, 0.0])
            c.set_goal(GOAL)
            assert np.allclose(
                paths.wait(lambda m: m["converged"], timeout=60)["waypoints"][-1], GOAL
            )
        with PlannerClient(connect=[f"tcp/127.0.0.1:{port}"], timeout=2) as plain:
            assert not plain.alive(timeout=1.0)  # no clear-text way in
    finally:
        assert stop(proc) == 0, service_output(proc)
