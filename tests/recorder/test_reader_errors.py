"""Files that are not recordings get one clear line from every command that reads recordings, not a traceback."""

import pytest

from services.cli import main as asa
from services.recorder.reader import UnreadableRecording, check_recording, read_metadata, read_recording


@pytest.fixture
def not_recordings(tmp_path):
    short = tmp_path / "short.mcap"
    short.write_bytes(b"hi\n")  # shorter than the magic (the mcap package's reader fails with struct.error)
    text = tmp_path / "notes.mcap"
    text.write_text("participant P07, group C\n" * 20)
    empty = tmp_path / "empty.mcap"
    empty.write_bytes(b"")
    return {short: "not an MCAP recording", text: "not an MCAP recording", empty: "empty", tmp_path: "cannot be read"}


def test_check_recording_names_the_file_and_what_is_wrong(not_recordings):
    for path, why in not_recordings.items():
        with pytest.raises(UnreadableRecording, match=why) as err:
            check_recording(path)
        assert str(path) in str(err.value)
        with pytest.raises(UnreadableRecording, match=why):
            list(read_recording(path))
        with pytest.raises(UnreadableRecording, match=why):
            read_metadata(path)


@pytest.mark.parametrize(
    "command",
    [
        ["replay", "{f}", "--fast"],
        ["eval", "--recording", "{f}"],
        ["export-study", "{f}", "--out", "{out}"],
        ["annotate", "{f}", "--out", "{out}"],
    ],
)
def test_every_reading_command_refuses_a_file_that_is_not_a_recording(command, not_recordings, tmp_path, capsys):
    path = next(p for p, why in not_recordings.items() if why == "not an MCAP recording")
    argv = [a.format(f=path, out=tmp_path / "out") for a in command]
    assert asa(argv) == 2
    err = capsys.readouterr().err
    assert f"{path}: not an MCAP recording" in err and "Traceback" not in err
    assert not (tmp_path / "out").exists()


@pytest.mark.parametrize("speed", ["0", "-2", "nan", "inf"])
def test_replay_refuses_a_speed_that_is_not_a_finite_positive_number(speed, tmp_path, capsys):
    assert asa(["replay", str(tmp_path / "any.mcap"), "--speed", speed]) == 2
    assert "--speed must be a finite number > 0" in capsys.readouterr().err
