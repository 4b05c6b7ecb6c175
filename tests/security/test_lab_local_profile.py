"""The lab-local profile: every service joins over TLS with its role's certificate, as a validating client."""

from __future__ import annotations

import subprocess
from pathlib import Path

import msgspec

from common.config import BusConfig, load_config
from services.launcher.profile import load_profile
from services.launcher.supervisor import child_argv
from tests.security.lab import CERTS_SH

ROLE_OF = {"router": "router", "arm_controller": "robot-host", "perception": "perception-box",
           "estimator": "estimator-box", "coordinator": "coordinator-host", "sensor_hub": "operator-station",
           "recorder": "recorder", "dashboard": "operator-station", "sim": "sim"}  # fmt: skip


class _BusTable(msgspec.Struct, frozen=True, kw_only=True):
    """Only the [bus] table of a service config (the service's own tables are ignored)."""

    bus: BusConfig = msgspec.field(default_factory=BusConfig)


def _bus_of(argv: list[str]) -> BusConfig:
    """The [bus] table a child would run with: its config file's, then its --set overrides."""
    config = Path(argv[argv.index("--config") + 1])
    sets = [argv[i + 1] for i, a in enumerate(argv) if a == "--set" and argv[i + 1].startswith("bus.")]
    return load_config(config, _BusTable, sets).bus


def test_every_lab_local_link_is_mutual_tls_with_the_roles_certificate():
    profile = load_profile("lab-local")
    assert profile.router_endpoint.startswith("tls/")
    assert {s.name for s in profile.services} == set(ROLE_OF)
    for entry in profile.services:
        bus = _bus_of(child_argv(entry, profile, profile.router_endpoint))
        role = ROLE_OF[entry.name]
        assert bus.tls is not None and bus.tls.cert == f"runs/certs/{role}.pem", entry.name
        assert bus.tls.root_ca == "runs/certs/lab-ca.pem"
        endpoints = bus.listen_endpoints() if entry.name == "router" else bus.connect_endpoints()
        assert endpoints and all(e.startswith("tls/") for e in endpoints), entry.name
        if entry.name == "router":
            assert bus.zenoh_config == "deploy/lab-local/router.json5"
        else:
            assert (bus.mode, bus.listen, bus.validate) == ("client", [], True), entry.name


def test_certs_sh_is_idempotent_and_force_renews(tmp_path: Path):
    run = lambda *a: subprocess.run(["bash", str(CERTS_SH), str(tmp_path), *a], check=True, capture_output=True)  # noqa: E731
    run()
    pem = (tmp_path / "robot-host.pem").read_bytes()
    run()
    assert (tmp_path / "robot-host.pem").read_bytes() == pem
    run("--force")
    assert (tmp_path / "robot-host.pem").read_bytes() != pem
    text = subprocess.run(["openssl", "x509", "-in", str(tmp_path / "robot-host.pem"), "-noout", "-subject", "-ext",
                           "subjectAltName"], check=True, capture_output=True, text=True).stdout  # fmt: skip
    assert "CN = robot-host" in text and "DNS:localhost" in text and "IP Address:127.0.0.1" in text
    ca, leaf = str(tmp_path / "lab-ca.pem"), str(tmp_path / "robot-host.pem")
    verify = subprocess.run(["openssl", "verify", "-CAfile", ca, leaf], capture_output=True, text=True)
    assert verify.returncode == 0, verify.stdout + verify.stderr


def test_certs_sh_adds_the_lab_addresses_and_can_keep_the_ca_key_elsewhere(tmp_path: Path):
    out, ca_dir = tmp_path / "hosts", tmp_path / "offline"
    args = ["--address", "router=192.168.10.1", "--address", "router=router.lab", "--ca-dir", str(ca_dir)]
    subprocess.run(["bash", str(CERTS_SH), str(out), *args], check=True, capture_output=True)
    assert (ca_dir / "lab-ca.key").exists() and not (out / "lab-ca.key").exists()
    assert (out / "lab-ca.pem").read_bytes() == (ca_dir / "lab-ca.pem").read_bytes()

    def san(role: str) -> str:
        argv = ["openssl", "x509", "-in", str(out / f"{role}.pem"), "-noout", "-ext", "subjectAltName"]
        return subprocess.run(argv, check=True, capture_output=True, text=True).stdout

    assert "IP Address:192.168.10.1" in san("router") and "DNS:router.lab" in san("router")
    assert "192.168.10.1" not in san("robot-host")
    verify = subprocess.run(["openssl", "verify", "-CAfile", str(out / "lab-ca.pem"), str(out / "router.pem")],
                            capture_output=True, text=True)  # fmt: skip
    assert verify.returncode == 0, verify.stdout + verify.stderr
    bad = subprocess.run(
        ["bash", str(CERTS_SH), str(out), "--address", "nobody=1.2.3.4"], capture_output=True, text=True
    )
    assert bad.returncode == 2 and "ROLE one of" in bad.stderr
