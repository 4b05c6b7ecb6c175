"""Transport security over real Zenoh on loopback: the lab-local router accepts only lab-CA certificates."""

from __future__ import annotations

import json
from pathlib import Path

import pytest
import zenoh

from common import keys
from common.config import BusConfig, ConfigError, TlsConfig
from common.messages import TaskEvent
from tests.integration.harness import wait_until
from tests.security.lab import TlsRouter, put_until


def _event(trial: int) -> TaskEvent:
    return TaskEvent(t_ns=1, participant="P01", group="C", task=1, trial=trial, kind="start")


def test_peers_with_lab_ca_certificates_exchange_messages_through_the_tls_router(tls_router: TlsRouter):
    key = keys.task_events(tls_router.site)
    got: list[int] = []
    # the experimenter's console (coordinator host) to the operator station's dashboard
    with tls_router.client("operator-station") as rx, tls_router.client("coordinator-host") as tx:
        rx.subscribe(key, TaskEvent, lambda k, m: got.append(m.trial))
        pub = tx.publisher(key, TaskEvent)
        assert put_until(lambda: pub.put(_event(7)), lambda: bool(got)), tls_router.log_text()[-2000:]
    assert set(got) == {7}


def test_a_certificate_from_another_ca_is_refused(tls_router: TlsRouter, foreign_certs: Path):
    with pytest.raises(zenoh.ZError, match="Unable to connect"):
        tls_router.client("operator-station", certs=foreign_certs, connect_timeout_s=1.0)
    wait_until(lambda: "invalid peer certificate" in tls_router.log_text(), 5, "the router's TLS refusal log")


def test_plain_tcp_to_the_tls_router_gets_no_session(tls_router: TlsRouter):
    conf = zenoh.Config()
    for path, value in (("mode", "client"), ("connect/endpoints", [f"tcp/127.0.0.1:{tls_router.port}"]),
                        ("scouting/multicast/enabled", False)):  # fmt: skip
        conf.insert_json5(path, json.dumps(value))
    with pytest.raises(zenoh.ZError, match="Unable to connect"):
        zenoh.open(conf)


def test_a_missing_certificate_names_the_file_and_the_fix(tmp_path: Path):
    from common.bus.zenoh_bus import zenoh_config

    tls = TlsConfig(root_ca=str(tmp_path / "lab-ca.pem"), cert=str(tmp_path / "x.pem"), key=str(tmp_path / "x.key"))
    with pytest.raises(ConfigError, match=r"bus.tls.root_ca: .*lab-ca.pem does not exist .*deploy/certs.sh"):
        zenoh_config(BusConfig(tls=tls))


def test_the_experimenter_console_joins_the_tls_lab_with_its_host_file(tls_router: TlsRouter, tmp_path: Path):
    import argparse

    from services.coordinator import console

    certs, role = tls_router.certs, "coordinator-host"
    host_file = tmp_path / f"{role}.json5"  # deploy/hosts/coordinator-host.json5 with this test's router and files
    host_file.write_text(json.dumps({
        "mode": "client", "connect": {"endpoints": [tls_router.endpoint]}, "listen": {"endpoints": []},
        "scouting": {"multicast": {"enabled": False}},
        "transport": {"link": {"tls": {"root_ca_certificate": str(certs / "lab-ca.pem"),
                                        "connect_certificate": str(certs / f"{role}.pem"),
                                        "connect_private_key": str(certs / f"{role}.key"), "enable_mtls": True}}},
    }))  # fmt: skip
    parser = argparse.ArgumentParser()
    console.add_arguments(parser)
    argv = ["start", "--participant", "P07", "--group", "C", "--task", "1", "--trial", "2", "--site", tls_router.site,
            "--zenoh-config", str(host_file), "--linger-s", "0.1"]  # fmt: skip
    got: list[int] = []
    with tls_router.client("operator-station") as rx:
        rx.subscribe(keys.task_events(tls_router.site), TaskEvent, lambda k, m: got.append(m.trial))
        assert put_until(lambda: console.run(parser.parse_args(argv)), lambda: bool(got), timeout_s=20.0)
    assert set(got) == {2}
    missing = parser.parse_args([*argv[:-4], "--zenoh-config", str(tmp_path / "nope.json5")])
    assert console.run(missing) == 2
