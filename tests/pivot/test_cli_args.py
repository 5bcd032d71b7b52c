"""Bad `snapsense run` arguments: one line on stderr, exit code 2, nothing written."""

from __future__ import annotations

import pytest

from pivot.cli import main


@pytest.mark.parametrize(
    "argv, needle",
    [
        (["run", "--dx", "abc"], "--dx must be a number"),
        (["run", "--dyaw", "nan"], "--dyaw must be finite"),
        (["run", "--seed", "-3"], "seed must be >= 0"),
        (["run", "--seed", "1.5"], "seed must be an integer"),
        (["run", "--profile", "nope"], "unknown profile 'nope'"),
        (["run", "--dx", "0.5"], "dx_m/dy_m"),
        (["run", "--bogus"], "unrecognized arguments"),
        ([], "a command is needed"),
    ],
)
def test_bad_arguments_exit_2_one_line(argv, needle, capsys, tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    with pytest.raises(SystemExit) as exc:
        raise SystemExit(main(argv))
    assert exc.value.code == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert needle in err[-1]
    if argv:
        assert len(err) == 1
    assert not (tmp_path / "runs").exists()


def test_existing_out_folder_is_refused(tmp_path, capsys):
    (tmp_path / "t").mkdir()
    assert main(["run", "--out", str(tmp_path / "t")]) == 2
    assert "exists already" in capsys.readouterr().err
