"""The shared argparse types, and the command lines that use them refusing impossible values before running."""

import argparse

import pytest

from common.argtypes import non_negative_seconds, positive_int, positive_seconds, task_list
from services.cli import main as asa


def test_each_type_takes_what_can_be_right_and_names_what_cannot():
    assert positive_int("3") == 3 and task_list(" 3, 1") == "3,1"
    assert non_negative_seconds("0") == 0.0 and positive_seconds("2.5") == 2.5
    refused = [
        (positive_int, "0", "must be at least 1"),
        (positive_int, "1.5", "is not a whole number"),
        (task_list, "1,1", "distinct tasks"),
        (task_list, "", "distinct tasks"),
        (non_negative_seconds, "-1", "must be at least 0 s"),
        (non_negative_seconds, "inf", "finite"),
        (positive_seconds, "0", "must be more than 0 s"),
        (positive_seconds, "soon", "is not a number of seconds"),
    ]
    for parse, text, message in refused:
        with pytest.raises(argparse.ArgumentTypeError, match=message):
            parse(text)


@pytest.mark.parametrize(
    ("argv", "message"),
    [
        (["up", "--for", "0"], "argument --for: must be more than 0 s"),
        (["eval", "--recording", "x.mcap", "--tolerance-s", "-1"], "argument --tolerance-s: must be at least 0 s"),
    ],
)
def test_the_commands_refuse_them_before_running(argv, message, capsys):
    with pytest.raises(SystemExit) as exit_:
        asa(argv)
    assert exit_.value.code == 2 and message in capsys.readouterr().err


def test_sim_calibration_into_a_file_exits_2(tmp_path, capsys):
    in_the_way = tmp_path / "calibration"
    in_the_way.write_text("a file")
    assert asa(["sim", "calibration", "--out", str(in_the_way)]) == 2
    assert f"cannot write to {in_the_way}" in capsys.readouterr().err


def test_the_operator_calibration_refuses_an_empty_population(capsys):
    from sim.operator.calibrate import main

    with pytest.raises(SystemExit) as exit_:
        main(["--participants", "0"])
    assert exit_.value.code == 2 and "--participants: must be at least 1, got 0" in capsys.readouterr().err
