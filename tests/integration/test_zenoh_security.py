"""Authenticated, access-controlled zenoh: real sessions on loopback with mTLS,
user-password authentication and the loop's ACL, credentials made by ``security-init``'s code
in the test. A peer without a valid certificate cannot connect; an authenticated watcher can
watch but cannot command the loop; the configured operator can."""

from __future__ import annotations

import json
from pathlib import Path

import pytest
import zenoh

from drivers.host.ports import free_port
from drivers.zenoh.session import open_session
from groundstation.launch.security import make_credentials
from groundstation.runtime.operator import ZenohOperatorPort
from groundstation.tui.client import LoopClient
from tests.helpers import wait_for
from tests.integration.loop_helpers import LoopThread, inproc_loop

pytest.importorskip("cryptography")


@pytest.fixture
def secure_loop(tmp_path: Path):
    creds = make_credentials(tmp_path / "creds", operators=["alice"], watchers=["bob"], passwords=True)
    endpoint = f"tls/127.0.0.1:{free_port()}"
    with open_session(listen=[endpoint], config_file=str(creds["loop"])) as session:
        loop, _, _ = inproc_loop(trajectory="hold:0.3")
        loop.handle("disarm", {}, loop.clock())
        loop.operator = ZenohOperatorPort(session, "inproc")
        runner = LoopThread(loop).start()
        try:
            yield loop, endpoint, creds, tmp_path
        finally:
            runner.stop()
            loop.operator.close()


def test_the_operator_commands_the_watcher_only_watches(secure_loop) -> None:
    loop, endpoint, creds, _ = secure_loop
    with LoopClient("inproc", [endpoint], name="alice", zenoh_config=str(creds["alice"])).open(wait_s=10.0) as alice:
        ok, reason = alice.request("arm", timeout_s=10.0)
        assert ok, reason
        wait_for(lambda: loop.safety.state.value == "ARMED", 10.0, what="armed by the operator")
        assert alice.request("disarm")[0]
    with LoopClient("inproc", [endpoint], name="bob", request_timeout_s=1.0, zenoh_config=str(creds["bob"])).open(
        wait_s=10.0
    ) as bob:
        assert bob.wait_status(timeout_s=10.0) is not None, "a watcher may read the status"
        for cmd in ("arm", "estop", "shutdown"):
            ok, reason = bob.request(cmd)
            assert not ok and "no reply" in reason, (cmd, reason)  # the ACL drops the query
        assert loop.safety.state.value == "DISARMED" and not loop.stop_requested.is_set()


def _without_certificate(conf_path: Path, out: Path) -> Path:
    conf = json.loads(conf_path.read_text())
    tls = conf["transport"]["link"]["tls"]
    for k in ("connect_private_key", "connect_certificate"):
        tls.pop(k, None)
    out.write_text(json.dumps(conf))
    return out


def test_a_peer_without_a_valid_certificate_or_password_cannot_connect(secure_loop) -> None:
    loop, endpoint, creds, tmp = secure_loop
    no_cert = _without_certificate(creds["alice"], tmp / "nocert.json5")
    wrong_password = json.loads(creds["alice"].read_text())
    wrong_password["transport"]["auth"]["usrpwd"]["password"] = "guess"
    (tmp / "wrongpw.json5").write_text(json.dumps(wrong_password))
    other = make_credentials(tmp / "other-ca", operators=["alice"])  # a certificate from another CA
    for label, conf in (
        ("no certificate", no_cert),
        ("wrong password", tmp / "wrongpw.json5"),
        ("another CA", other["alice"]),
    ):
        with pytest.raises(zenoh.ZError):
            open_session(connect=[endpoint], config_file=str(conf)).close()
            pytest.fail(f"{label}: connected")
    with pytest.raises(zenoh.ZError):  # plain TCP to the TLS endpoint
        open_session(connect=[endpoint.replace("tls/", "tcp/")]).close()
    assert loop.safety.state.value == "DISARMED"


def test_the_secured_loop_still_reaches_a_plain_sitl_on_the_loopback_and_flies(tmp_path: Path) -> None:
    """The default credentials (mTLS + ACL, no passwords): the loop's session connects to an
    unauthenticated simulator on 127.0.0.1 (the ACL's loopback vehicle) and arms on its telemetry;
    an operator commands it over TLS."""
    from groundstation.launch.sim_process import SimProcess
    from tests.integration.loop_helpers import loop_against

    creds = make_credentials(tmp_path / "creds", operators=["alice"])
    endpoint = f"tls/127.0.0.1:{free_port()}"
    sim = SimProcess(vehicle_id="sec", seed=2).start()
    try:
        with open_session(listen=[endpoint], connect=[sim.endpoint], config_file=str(creds["loop"])) as session:
            operator = ZenohOperatorPort(session, "sec")
            with loop_against(
                sim.endpoint, "sec", None, trajectory="hold:0.2", stale_after_s=1.0, operator=operator, session=session
            ) as loop:
                runner = LoopThread(loop).start()
                try:
                    with LoopClient("sec", [endpoint], name="alice", zenoh_config=str(creds["alice"])).open(
                        wait_s=10.0
                    ) as alice:
                        wait_for(
                            lambda: (alice.latest() or {}).get("link", {}).get("connected"),
                            20.0,
                            what="telemetry at the secured loop",
                        )
                        ok, reason = alice.request("arm", timeout_s=10.0)
                        assert ok, reason
                        wait_for(lambda: loop.safety.state.value == "ARMED", 10.0, what="armed")
                finally:
                    runner.stop()
                    operator.close()
    finally:
        sim.stop()


def test_a_bad_config_file_is_named() -> None:
    with pytest.raises(ValueError, match="nowhere.json5"):
        open_session(config_file="nowhere.json5")
