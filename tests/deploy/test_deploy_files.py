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
def test_every_host_config_is_a_valid_zenoh_config_with_multicast_off(path):
    zenoh.Config.from_file(str(path))
    conf = zenoh_config(BusConfig(zenoh_config=str(path), mode="router" if "router" in path.stem else "peer"))
    assert "false" in conf.get_json("scouting/multicast/enabled")
    listen = conf.get_json("listen/endpoints")
    assert "0.0.0.0" not in listen and "192.168.10." in listen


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
