"""Issue 12, Zenoh security exercised: the shipped secure configs (TLS, user/password, ACL) on a
real router on loopback; an unauthorised peer can neither publish under the vehicle's key
nor read it, and a wrong password or a missing CA cannot even connect."""

from __future__ import annotations

import json
import shutil
import socket
import subprocess
import threading
from collections.abc import Iterator
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import pytest
import zenoh

from smlc_rover.ports import free_port

CONFIG = Path(__file__).resolve().parents[2] / "config"
KEY = "smlc/rover1/v1/sample"
USERS = {"rover1": "rover-pw", "dashboard": "dash-pw", "intruder": "intruder-pw"}

pytestmark = pytest.mark.skipif(shutil.which("openssl") is None, reason="needs openssl")


def make_certificates(directory: Path) -> None:
    """A CA and a router certificate for 127.0.0.1 signed by it."""

    def run(*args: str) -> None:
        subprocess.run(["openssl", *args], cwd=directory, check=True, capture_output=True)

    run(
        "req",
        "-x509",
        "-newkey",
        "rsa:2048",
        "-nodes",
        "-keyout",
        "ca.key",
        "-out",
        "ca.pem",
        "-days",
        "2",
        "-subj",
        "/CN=smlc-test-ca",
    )
    run(
        "req",
        "-newkey",
        "rsa:2048",
        "-nodes",
        "-keyout",
        "router.key",
        "-out",
        "router.csr",
        "-subj",
        "/CN=localhost",
    )
    (directory / "ext.cnf").write_text(
        "subjectAltName=IP:127.0.0.1,DNS:localhost\nbasicConstraints=CA:FALSE\nextendedKeyUsage=serverAuth\n"
    )
    run(
        "x509",
        "-req",
        "-in",
        "router.csr",
        "-CA",
        "ca.pem",
        "-CAkey",
        "ca.key",
        "-CAcreateserial",
        "-out",
        "router.pem",
        "-days",
        "2",
        "-extfile",
        "ext.cnf",
    )


def shipped(name: str, **changes: Any) -> zenoh.Config:
    """A shipped config with `changes` (keys with / for nesting) laid over it."""
    config = zenoh.Config.from_file(str(CONFIG / name))
    for key, value in changes.items():
        config.insert_json5(key, json.dumps(value))
    return config


@dataclass
class SecureRouter:
    """The shipped secure router on a loopback TLS port, and clients of it."""

    directory: Path
    endpoint: str
    sessions: list[zenoh.Session] = field(default_factory=list)

    def client(self, name: str, user: str | None, password: str | None, ca: bool = True) -> zenoh.Session:
        changes: dict[str, Any] = {"connect/endpoints": [self.endpoint]}
        if ca:
            changes["transport/link/tls/root_ca_certificate"] = str(self.directory / "ca.pem")
        else:
            changes["transport/link/tls"] = {}
        if user is None:
            changes["transport/auth"] = {}
        else:
            changes["transport/auth/usrpwd"] = {"user": user, "password": password}
        session = zenoh.open(shipped(name, **changes))
        self.sessions.append(session)
        return session


@pytest.fixture
def router(tmp_path: Path) -> Iterator[SecureRouter]:
    make_certificates(tmp_path)
    (tmp_path / "users.txt").write_text("".join(f"{u}:{p}\n" for u, p in USERS.items()))
    endpoint = f"tls/127.0.0.1:{free_port(socket.SOCK_STREAM)}"
    session = zenoh.open(
        shipped(
            "zenoh-router-secure.json5",
            **{
                "listen/endpoints": [endpoint],
                "transport/link/tls/listen_private_key": str(tmp_path / "router.key"),
                "transport/link/tls/listen_certificate": str(tmp_path / "router.pem"),
                "transport/auth/usrpwd/dictionary_file": str(tmp_path / "users.txt"),
            },
        )
    )
    rig = SecureRouter(tmp_path, endpoint, [session])
    yield rig
    for s in reversed(rig.sessions):
        s.close()


class Inbox:
    """Payloads a subscriber received, with an event per arrival."""

    def __init__(self, session: zenoh.Session, key: str) -> None:
        self.payloads: list[str] = []
        self.arrived = threading.Condition()
        self.subscriber = session.declare_subscriber(key, self._on)

    def _on(self, sample: zenoh.Sample) -> None:
        with self.arrived:
            self.payloads.append(sample.payload.to_string())
            self.arrived.notify_all()

    def wait_for(self, payload: str, timeout: float = 10.0) -> bool:
        with self.arrived:
            return self.arrived.wait_for(lambda: payload in self.payloads, timeout)


def test_only_the_rover_publishes_and_only_dashboards_read(router: SecureRouter) -> None:
    rover = router.client("zenoh-client-secure.json5", "rover1", USERS["rover1"])
    dashboard = router.client("zenoh-dashboard-secure.json5", "dashboard", USERS["dashboard"])
    intruder = router.client("zenoh-client-secure.json5", "intruder", USERS["intruder"])
    seen_by_dashboard = Inbox(dashboard, "smlc/**")
    seen_by_intruder = Inbox(intruder, "smlc/**")
    seen_by_rover = Inbox(rover, "smlc/**")
    # Both subscriptions must have reached the router: retry the rover's put until the
    # dashboard sees it (an ACL can only be shown to deny once it has been shown to allow).
    for attempt in range(50):
        rover.put(KEY, f"rover {attempt}")
        if seen_by_dashboard.wait_for(f"rover {attempt}", timeout=0.2):
            break
    else:
        pytest.fail("the authorised dashboard never received the rover's sample")
    intruder.put(KEY, "forged by the intruder")  # publishing under the vehicle's key
    dashboard.put(KEY, "forged by the dashboard")  # dashboards may only read
    rover.put(KEY, "marker")  # everything before it has been routed once this arrives
    assert seen_by_dashboard.wait_for("marker")
    assert "forged by the intruder" not in seen_by_dashboard.payloads
    assert "forged by the dashboard" not in seen_by_rover.payloads
    assert not any(p.startswith("rover") or p == "marker" for p in seen_by_intruder.payloads)


def test_an_intruder_cannot_query_the_vehicle(router: SecureRouter) -> None:
    rover = router.client("zenoh-client-secure.json5", "rover1", USERS["rover1"])
    queryable = rover.declare_queryable(
        "smlc/rover1/v1/status", lambda query: query.reply(query.key_expr, "ACTIVE")
    )
    dashboard = router.client("zenoh-dashboard-secure.json5", "dashboard", USERS["dashboard"])
    intruder = router.client("zenoh-client-secure.json5", "intruder", USERS["intruder"])
    answers: list[str] = []
    for _ in range(50):
        answers = [
            r.ok.payload.to_string() for r in dashboard.get("smlc/rover1/v1/status", timeout=0.5) if r.ok
        ]
        if answers:
            break
    assert answers == ["ACTIVE"]
    replies = list(intruder.get("smlc/rover1/v1/status", timeout=1.0))
    assert [r for r in replies if r.ok] == []
    queryable.undeclare()


@pytest.mark.parametrize(
    "user, password, ca",
    [
        ("rover1", "wrong", True),  # a wrong password
        (None, None, True),  # no credentials
        ("rover1", USERS["rover1"], False),  # no CA: the router's certificate is not trusted
    ],
)
def test_without_valid_credentials_and_ca_a_client_cannot_connect(
    router: SecureRouter, user, password, ca
) -> None:
    with pytest.raises(zenoh.ZError, match="Unable to connect"):
        router.client("zenoh-client-secure.json5", user, password, ca=ca)
