"""tyro's usage errors (a bad value, a missing or unknown option) are one line on stderr, exit code 2."""

from __future__ import annotations

import pytest

from mmots.cli import main
from mmots.cli.options import usage_error_line


@pytest.mark.parametrize(
    ("argv", "expected"),
    [
        (
            ["train-dt", "--dataset", "DS", "--out", "M", "--max-steps", "-1"],
            "max_steps: input should be greater than or equal to 1, got -1",
        ),
        (
            ["train-dt", "--dataset", "DS", "--out", "M", "--max-steps", "abc"],
            "--max-steps: expected an integer, got 'abc'",
        ),
        (["train-dt", "--out", "M"], "missing required option --dataset DS"),
        (
            ["evaluate", "--policy", "scripted", "--bogus"],
            "Unrecognized options: --bogus (mmots evaluate --help",
        ),
        (
            ["evaluate", "--policy", "scripted", "--start-jitter-m", "x"],
            "--start-jitter-m: expected a number, got 'x'",
        ),
    ],
)
def test_a_usage_error_is_one_line_naming_the_option(capsys, argv, expected):
    assert main(argv) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and not {"╭", "│", "╰", "|", "+-"} & set(err.split()), err
    assert err.startswith(f"mmots {argv[0]}: error: ") and expected in err, err


def test_help_is_still_the_full_screen(capsys):
    assert main(["train-dt", "--help"]) == 0
    out = capsys.readouterr().out
    assert "--max-steps" in out and out.count("\n") > 20


def test_the_box_is_read_up_to_its_rule():
    box = (
        "╭─ Value error ──────────╮\n"
        "│ Error parsing --seed:  │\n"
        "│ invalid literal for int() with base 10: 'x' │\n"
        "│ ─────────────────────── │\n"
        "│ For full helptext, see mmots demo --help │\n"
        "╰────────────────────────╯\n"
    )
    assert usage_error_line(box, "demo") == "--seed: expected an integer, got 'x'"
    plain = (  # what rich writes on some plain streams: a title, rules, no frame
        " Required options   \n ------------------ \n  Missing from mmots train-dt:  \n      --dataset DS \n"
        "  ------------------\n  For full helptext, run:  \n      mmots train-dt --help  \n"
    )
    assert usage_error_line(plain, "train-dt") == "missing required option --dataset DS"


def test_missing_required_options_are_named_with_what_they_expect(capsys):
    assert main(["train-dt"]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1, err
    assert err == (
        "mmots train-dt: error: missing required options --dataset DS: dataset directory written by mmots "
        "collection; --out M: model directory to write (replaced atomically): missing or empty, or with "
        "--overwrite a model mmots wrote that holds nothing else\n"
    )


def test_a_missing_positional_argument_is_named_too(capsys):
    assert main(["dataset-info"]) == 2
    err = capsys.readouterr().err
    assert (
        err
        == "mmots dataset-info: error: missing required option DS: dataset directory (written by mmots collect)\n"
    )


@pytest.mark.parametrize(
    ("name", "text", "kind"),
    [("bad.json", "{bad", "JSON"), ("bad.toml", "x = [", "TOML"), ("bad.yaml", "a: [1, 2", "YAML")],
)
def test_a_config_file_that_does_not_parse_is_named_in_one_line(tmp_path, capsys, name, text, kind):
    path = tmp_path / name
    path.write_text(text)
    assert main(["train-dt", "--dataset", "DS", "--out", "M", "--config", str(path)]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "Traceback" not in err, err
    assert err.startswith(f"mmots train-dt: error: config: {str(path)!r} is not valid {kind} ("), err


def test_an_unreadable_config_file_is_a_value_error_naming_it(tmp_path, monkeypatch):
    from pathlib import Path

    from mmots._config import read_config_file

    path = tmp_path / "c.json"
    path.write_text("{}")

    def refuse(self, *args, **kwargs):
        raise PermissionError(13, "Permission denied")

    monkeypatch.setattr(Path, "read_text", refuse)  # root reads any file: the refusal is simulated
    with pytest.raises(ValueError, match=r"^config: cannot read '.*c\.json' \(Permission denied\)$"):
        read_config_file(path)


def test_help_into_a_closed_pipe_prints_no_traceback():
    """``mmots evaluate --help | head -1``: the reader leaves early; no BrokenPipe traceback."""
    import subprocess
    import sys

    p = subprocess.Popen(
        [sys.executable, "-m", "mmots", "evaluate", "--help"], stdout=subprocess.PIPE, stderr=subprocess.PIPE
    )
    assert p.stdout is not None and p.stderr is not None
    p.stdout.close()  # before the child writes: its first write fails with EPIPE
    err = p.stderr.read().decode()
    p.wait(60)
    assert "Traceback" not in err and "BrokenPipe" not in err, err
