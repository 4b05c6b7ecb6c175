"""The files under deploy/ stay true to the code: host configs load, units run real commands, profiles parse."""

from __future__ import annotations

import configparser
import subprocess
import sys
from pathlib import Path

import pytest
import zenoh

from common.bus.zenoh_bus import zenoh_config
from common.config import BusConfig
from services.cli import COMMANDS
from services.launcher.profile import PROFILE_DIR, load_profile

REPO = Path(__file__).resolve().parents[2]


@pytest.mark.parametrize("path", sorted((REPO / "deploy/hosts").glob("*.json5")), ids=lambda p: p.stem)
def test_every_host_config_is_a_tls_client_of_the_router_or_the_router_with_multicast_off(path):
    import json

    router = "router" in path.stem
    conf = zenoh_config(BusConfig(zenoh_config=str(path), mode="router" if router else "client"))
    assert "false" in conf.get_json("scouting/multicast/enabled")
    tls = json.loads(conf.get_json("transport/link/tls"))
    assert tls["enable_mtls"] is True and tls["root_ca_certificate"] == "/etc/asa/certs/lab-ca.pem"
    if router:
        assert json.loads(conf.get_json("listen/endpoints")) == ["tls/192.168.10.1:7447"]
        assert tls["listen_certificate"] == "/etc/asa/certs/router.pem"
    else:  # a client: no listener, no peer links around the router's access control
        assert json.loads(conf.get_json("mode")) == "client" and json.loads(conf.get_json("listen/endpoints")) == []
        assert json.loads(conf.get_json("connect/endpoints")) == ["tls/192.168.10.1:7447"]
        assert tls["connect_certificate"] == f"/etc/asa/certs/{path.stem}.pem"


def test_the_lab_router_enforces_the_lab_local_access_control():
    lab = zenoh.Config.from_file(str(REPO / "deploy/hosts/router-host.json5")).get_json("access_control")
    local = zenoh.Config.from_file(str(REPO / "deploy/lab-local/router.json5")).get_json("access_control")
    assert lab == local and '"enabled":true' in lab.replace(" ", "")


def test_every_lab_service_is_a_client_with_its_host_roles_certificate():
    from common.config import load_config
    from services.launcher.profile import load_profile
    from tests.security.test_lab_local_profile import ROLE_OF, _BusTable

    profile = load_profile("lab")
    assert profile.router_endpoint == "tls/192.168.10.1:7447"
    for entry in profile.services:
        bus = load_config(REPO / entry.config, _BusTable, []).bus
        host = Path(bus.zenoh_config).stem
        if entry.name == "router":
            assert bus.mode == "router" and host == "router-host"
        else:
            assert bus.mode == "client" and host == ROLE_OF[entry.name], entry.name


@pytest.mark.parametrize("path", sorted((REPO / "deploy/systemd").glob("*.service")), ids=lambda p: p.name)
def test_systemd_units_restart_on_failure_and_stop_with_sigterm(path):
    unit = configparser.ConfigParser(strict=False, interpolation=None)
    unit.read(path)
    assert "network-online.target" in unit["Unit"]["After"]
    assert unit["Service"]["Restart"] == "on-failure"
    assert unit["Service"]["KillSignal"] == "SIGTERM"
    cmd = unit["Service"]["ExecStart"].split()
    assert cmd[0].endswith("/asa")
    assert cmd[1] == "%i" or cmd[1] in {c.name for c in COMMANDS}


@pytest.mark.parametrize("path", sorted(PROFILE_DIR.glob("*.toml")), ids=lambda p: p.stem)
def test_every_profile_loads_and_names_existing_commands_and_configs(path):
    profile = load_profile(str(path))
    names = {c.name for c in COMMANDS}
    for entry in profile.services:
        assert (entry.command or [entry.name])[0] in names
        if entry.config:
            assert (REPO / entry.config).exists(), entry.config


def test_asa_help_lists_every_subcommand_with_its_line():
    out = subprocess.run([sys.executable, "-m", "services.cli", "--help"], capture_output=True, text=True, cwd=REPO)
    assert out.returncode == 0
    for cmd in COMMANDS:
        assert cmd.name in out.stdout


def test_ci_runs_the_test_script():
    assert "deploy/test.sh" in (REPO / ".ci/run").read_text()


def test_readme_shows_the_two_commands_first_and_the_whole_key_table():
    from common.keys import key_table

    readme = (REPO / "README.md").read_text()
    first_block = readme.split("```bash", 1)[1].split("```", 1)[0]
    assert "deploy/up.sh" in first_block and "deploy/test.sh" in first_block
    for key, message, publisher in key_table("<site>"):
        assert f"| `{key}` | {message} | {publisher} |" in readme


def test_every_service_config_in_deploy_loads_into_its_service_config():
    from common.config import load_config
    from services.cli import COMMANDS, _resolve

    services = {c.name: _resolve(c.target) for c in COMMANDS if ":" in c.target}
    for path in sorted((REPO / "deploy/config").glob("*.toml")):
        cls = services.get(path.stem)
        if cls is not None and hasattr(cls, "Config"):
            load_config(path, cls.Config)


def test_every_lab_config_loads_into_its_service_config():
    from common.config import load_config
    from services.cli import COMMANDS, _resolve

    services = {c.name: _resolve(c.target) for c in COMMANDS if ":" in c.target}
    services["recorder"] = _resolve("services.recorder.node:Recorder")
    for path in sorted((REPO / "deploy/config/lab").glob("*.toml")):
        load_config(path, services[path.stem].Config)
