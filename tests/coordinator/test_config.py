"""The coordinator's TOML configuration: what deploys, and what is refused with a named field."""

from pathlib import Path

import pytest

from common.config import ConfigError, load_config
from services.coordinator.config import CoordinatorConfig

DEPLOY = Path("deploy/config/coordinator.toml")


def load_with(tmp_path: Path, text: str) -> CoordinatorConfig:
    path = tmp_path / "coordinator.toml"
    path.write_text(text)
    return load_config(path, CoordinatorConfig)


def test_deploy_config_decodes_to_the_paper_setup():
    cfg = load_config(DEPLOY, CoordinatorConfig)
    assert cfg.groups == {"A": "manual", "B": "geometry", "C": "affect"}
    assert (cfg.affect.theta, cfg.affect.hold_s, cfg.affect.max_gap_s, cfg.affect.cooldown_s) == (0.5, 1.0, 0.5, 10.0)
    assert cfg.episode.level == "medium" and cfg.episode.target_query_timeout_s == 0.2
    assert [t.task for t in cfg.tasks] == [1, 2, 3]
    assert cfg.task_offsets(1).offset_for("red_block") == (0.0, 0.0, 0.02)
    assert cfg == CoordinatorConfig()  # running without a file behaves like the deployed file


def test_object_instances_use_their_class_offset_and_unknown_objects_the_task_offset():
    task2 = CoordinatorConfig().task_offsets(2)
    assert task2.offset_for("tube_rack") == (0.0, 0.0, 0.03)
    assert task2.offset_for("tube_rack_1") == (0.0, 0.0, 0.03)
    assert task2.offset_for("test_tube_4") == (0.0, 0.0, -0.03)  # an upright tube: fingers around its top
    assert task2.offset_for("funnel") == (0.0, 0.0, 0.03)


def test_a_downward_offset_stops_at_the_tcp_floor_and_others_are_left_alone():
    from services.coordinator.config import floored_offset

    assert floored_offset((0.0, 0.0, -0.03), 0.02, 0.105) == pytest.approx((0.0, 0.0, -0.03))  # upright tube
    assert floored_offset((0.0, 0.0, -0.03), 0.02, 0.016) == pytest.approx((0.0, 0.0, 0.004))  # lying tube
    assert floored_offset((0.01, 0.0, 0.03), 0.02, 0.0) == (0.01, 0.0, 0.03)
    assert CoordinatorConfig().task_offsets(2).min_tcp_z_m == 0.02


def test_participant_policy_overrides_the_group_policy():
    cfg = load_config(DEPLOY, CoordinatorConfig, ["participants.P07='manual'"])
    assert cfg.policy_for("P07", "C") == "manual"
    assert cfg.policy_for("P08", "C") == "affect"
    assert cfg.policy_for("P08", "D") is None


@pytest.mark.parametrize(
    ("text", "field"),
    [
        ("[affect]\ntheta = 1.2", "affect.theta"),
        ("[affect]\ntheta = -0.1", "affect.theta"),
        ("[affect]\ntheta = nan", "affect.theta"),
        ("[affect]\nhold_s = -1.0", "affect.hold_s"),
        ("[affect]\ncooldown_s = inf", "affect.cooldown_s"),
        ("[episode]\ntarget_query_timeout_s = 0.0", "episode.target_query_timeout_s"),
        ("[geometry]\nradius_m = 0.0", "geometry.radius_m"),
        ("[groups]\nC = 'magic'", "Invalid enum value 'magic'"),
        ("[affect]\nthetta = 0.5", "affect"),
        ("[[tasks]]\ntask = 1\napproach_offset = [0.0, 0.1]", "tasks[0].approach_offset"),
        ("[[tasks]]\ntask = 1\napproach_offset = [0.0, 0.0, nan]", "tasks[0].approach_offset[2]"),
        ("[[tasks]]\ntask = 1\napproach_offset = [0.0, 0.0, 10.0]", "tasks[0].approach_offset[2]"),
        (
            "[[tasks]]\ntask = 1\napproach_offset = [0, 0, 0.1]\nobjects = { pink_cup = [0, inf, 0] }",
            "'pink_cup' is [0.0, inf, 0.0]",
        ),
    ],
)
def test_invalid_values_are_refused_naming_the_field(tmp_path, text, field):
    with pytest.raises(ConfigError, match=field.replace("[", r"\[").replace("]", r"\]")):
        load_with(tmp_path, text)


def test_repeated_task_is_refused(tmp_path):
    text = "[[tasks]]\ntask = 2\napproach_offset = [0, 0, 0.1]\n[[tasks]]\ntask = 2\napproach_offset = [0, 0, 0.2]"
    with pytest.raises(ConfigError, match=r"tasks \[2\] are configured more than once"):
        load_with(tmp_path, text)


def test_failure_details_must_not_be_empty(tmp_path):
    with pytest.raises(ConfigError, match="failure_details"):
        load_with(tmp_path, "[geometry]\nfailure_details = []")
