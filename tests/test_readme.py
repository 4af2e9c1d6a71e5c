"""The README's "Use it from Python" block runs as it stands (extracted between its markers, run verbatim)."""

import os
import re
import runpy
from pathlib import Path

import pytest

REPO = Path(__file__).parents[1]
START, END = "<!-- python-example:start -->", "<!-- python-example:end -->"


def readme_python_example() -> str:
    """The code of the one fenced ``python`` block between the README's python-example markers."""
    text = (REPO / "README.md").read_text(encoding="utf-8")
    assert text.count(START) == 1 and text.count(END) == 1, "one python-example block in README.md"
    between = text[text.index(START) + len(START) : text.index(END)]
    blocks = re.findall(r"```python\n(.*?)```", between, flags=re.S)
    assert len(blocks) == 1, "one fenced python block between the markers"
    return blocks[0]


def test_the_readme_python_example_loads_flies_plots_and_evaluates(tmp_path, monkeypatch, capsys):
    code = readme_python_example()
    if not (REPO / "results" / "models" / "maidt-seed0" / "model.safetensors").is_file():
        pytest.skip("results/models/maidt-seed0 is not checked out")
    (tmp_path / "results").symlink_to(REPO / "results")  # the block's relative results/ paths, read only
    monkeypatch.chdir(tmp_path)
    script = tmp_path / "readme_example.py"
    script.write_text(code, encoding="utf-8")
    runpy.run_path(str(script), run_name="__main__")
    out = capsys.readouterr().out
    png = tmp_path / "out" / "maidt_trajectory.png"
    assert png.is_file() and png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    assert f"wrote {os.path.join('out', 'maidt_trajectory.png')}" in out
    assert re.search(r"success \d+% \(Wilson 95 %: \d+%-\d+%\)", out), out
