import pytest

from common.config import BusConfig, ConfigError, ServiceConfig, load_config, parse_overrides


def test_a_valid_file_decodes_into_typed_fields(tmp_path):
    p = tmp_path / "svc.toml"
    p.write_text('[bus]\nsite = "lab"\nconnect = ["tcp/10.0.0.2:7447"]\n[runtime]\nhealth_period_s = 2.0\n')
    cfg = load_config(p, ServiceConfig)
    assert cfg.bus.site == "lab" and cfg.bus.connect == ["tcp/10.0.0.2:7447"]
    assert cfg.bus.mode == "peer"  # the rest of the table keeps its defaults
    assert cfg.runtime.health_period_s == 2.0


def test_wrong_type_names_file_field_and_reason(tmp_path):
    p = tmp_path / "bad.toml"
    p.write_text("[bus]\nconnect = [7447]\n")
    with pytest.raises(ConfigError) as err:
        load_config(p, ServiceConfig)
    assert str(err.value) == f"{p}: field bus.connect[0]: Expected `str`, got `int`"


def test_unknown_field_is_refused(tmp_path):
    p = tmp_path / "typo.toml"
    p.write_text("[bus]\nconect = []\n")
    with pytest.raises(ConfigError, match=r"field bus: Object contains unknown field `conect`"):
        load_config(p, ServiceConfig)


def test_invalid_toml_and_missing_file_are_clear(tmp_path):
    p = tmp_path / "x.toml"
    p.write_text("[bus\n")
    with pytest.raises(ConfigError, match="not valid TOML"):
        load_config(p, ServiceConfig)
    with pytest.raises(ConfigError, match="no such configuration file"):
        load_config(tmp_path / "missing.toml", ServiceConfig)


def test_overrides_take_toml_values_and_plain_strings():
    assert parse_overrides(["bus.lease_ms=100", "bus.site=lab", 'bus.listen=["tcp/1.2.3.4:1"]']) == {
        "bus": {"lease_ms": 100, "site": "lab", "listen": ["tcp/1.2.3.4:1"]}
    }
    cfg = load_config(None, ServiceConfig, ["bus.mode=client"])
    assert cfg.bus == BusConfig(mode="client")
    assert cfg.bus.connect_endpoints() == ["tcp/127.0.0.1:7447"]
    with pytest.raises(ConfigError, match="field bus.mode"):
        load_config(None, ServiceConfig, ["bus.mode=satellite"])
    with pytest.raises(ConfigError, match="not of the form"):
        parse_overrides(["nonsense"])
