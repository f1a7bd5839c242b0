"""Bad input to any command is one line on stderr, exit status 2, no traceback, checked before anything runs."""

from __future__ import annotations

import pytest

from vtdata.cli import main as cli_main

# (argv with {tmp} for a scratch folder, a fragment the one line must hold)
CASES = [
    (["record", "--max-seconds", "nan"], "'nan' is not a finite number"),
    (["record", "--max-seconds", "inf"], "'inf' is not a finite number"),
    (["record", "--max-seconds", "-1", "--out", "{tmp}/a"], "--max-seconds must be a finite number > 0"),
    (["record", "--seed", "-1", "--out", "{tmp}/a"], "--seed must be >= 0"),
    (["record", "--episodes", "two"], "'two' is not an integer"),
    (["record", "--proprio-rate", "100", "--out", "{tmp}/a"], "--proprio-rate only applies to raw logs"),
    (["record", "--out", "/proc/vtdata-test/ds", "--episodes", "1"], "cannot write /proc/vtdata-test/ds"),
    (["record", "--out", "{tmp}/file.txt"], "exists and is not a folder"),
    (["record", "--out", "{tmp}/notes", "--overwrite"], "is not a dataset"),
    (["teleop", "--device", "joystick", "--out", "{tmp}/t"], "Available devices"),
    (["teleop", "--device", "keyscript:x", "--max-seconds", "nan", "--out", "{tmp}/t"], "not a finite number"),
    (["teleop", "--device", "keyscript:{tmp}/bad.keys", "--out", "{tmp}/t"], "must be a finite number >= 0"),
    (["info", "{tmp}/none"], "not a LeRobot dataset"),
    (["info", "{tmp}/broken"], "malformed"),
    (["view", "{tmp}/none"], "not a LeRobot dataset"),
    (["view", "{tmp}/broken", "--save", "x.txt"], "--save must name a .rrd file"),
    (["convert", "{tmp}/junk.mcap", "--out", "{tmp}/c"], "junk.mcap"),
    (["convert", "{tmp}/junk.mcap", "--out", "{tmp}/c", "--tactile-window", "0"], "--tactile-window must be >= 1"),
    (["import-rig", "{tmp}/junk.mcap", "--mapping", "{tmp}/bad.json", "--out", "{tmp}/r"], "not valid JSON"),
    (["train-encoder", "{tmp}/none", "--every", "0"], "--steps and --every must be >= 1"),
    (["train-encoder", "{tmp}/none", "--steps", "0"], "--steps and --every must be >= 1"),
    (["train-encoder", "{tmp}/none"], "not a LeRobot dataset"),
    (["encode", "{tmp}/none", "--vision", "clip"], "Unknown vision encoder"),
    (["train-wm", "--dataset", "{tmp}/none", "--out", "{tmp}/file.txt"], "is a file"),
    (["train-wm", "--dataset", "{tmp}/none", "--out", "{tmp}/w", "--steps", "0"], "steps and batch_size must be >= 1"),
    (["train-wm", "--dataset", "{tmp}/none", "--out", "{tmp}/w", "--lr", "nan"], "not a finite number"),
    (["train-wm", "--dataset", "{tmp}/none", "--out", "{tmp}/notes"], "holds files but no checkpoint"),
    (["train-wm", "--dataset", "{tmp}/none", "--out", "{tmp}/w", "--resume"], "no checkpoint"),
    (["eval-plan", "--task", "fly", "--checkpoint", "oracle"], "Available tasks"),
    (["eval-plan", "--task", "push", "--checkpoint", "oracle", "--trials", "0"], "trials and attempts must be >= 1"),
    (["eval-plan", "--task", "push", "--checkpoint", "oracle", "--seed", "-1"], "need seed >= 0"),
    (["eval-plan", "--task", "push", "--checkpoint", "{tmp}/file.txt"], "not a valid world-model checkpoint"),
    (["eval-plan", "--task", "push", "--checkpoint", "oracle", "--protocol", "mine"], "Unknown protocol"),
    (["eval-rollouts", "--checkpoint", "{tmp}/none.pt"], "No checkpoint"),
    (["tactile-sheet", "--finger", "toe"], "Available fingers"),
    (["tactile-sheet", "--out", "{tmp}/s.jpg"], "must name a .png"),
    (["study", "--tasks", "fly"], "Unknown task"),
    (["study", "--out", "{tmp}/s", "--stages", "nope"], "Unknown stage"),
    (["repair", "{tmp}/none"], "not a LeRobot dataset"),
    (["upgrade", "{tmp}/none"], "not a LeRobot dataset"),
    (["frobnicate"], "invalid choice"),
]


@pytest.fixture
def scratch(tmp_path):
    (tmp_path / "file.txt").write_text("a file, not a folder")
    (tmp_path / "notes").mkdir()
    (tmp_path / "notes" / "thesis.tex").write_text("do not delete me")
    (tmp_path / "broken" / "meta").mkdir(parents=True)
    (tmp_path / "broken" / "meta" / "info.json").write_text("{not json")
    (tmp_path / "junk.mcap").write_bytes(b"\x00" * 64)
    (tmp_path / "bad.json").write_text("{not json")
    (tmp_path / "bad.keys").write_text("0.5 W\nnan B\n")
    return tmp_path


@pytest.mark.parametrize(("argv", "fragment"), CASES, ids=[" ".join(a)[:60] for a, _ in CASES])
def test_bad_input_is_one_clear_line(argv, fragment, scratch, capsys):
    args = [a.replace("{tmp}", str(scratch)) for a in argv]
    assert cli_main(args) == 2
    err = capsys.readouterr().err.strip()
    assert "Traceback" not in err
    assert len(err.splitlines()) == 1, err
    assert fragment in err, err
    assert (scratch / "notes" / "thesis.tex").is_file()  # nothing that was not a dataset was touched
