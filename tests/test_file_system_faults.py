"""File-system faults end in one line naming the path (exit 2), never a traceback: an output path
under a file, a folder that cannot be written, a full disk."""

from __future__ import annotations

import errno
from pathlib import Path

import pytest

from toolkit.cli import main


def _one_line(capsys) -> str:
    lines = [x for x in capsys.readouterr().err.strip().splitlines() if x.strip() and "%|" not in x]
    assert len(lines) == 1 and lines[0].startswith("grasptk "), lines
    return lines[0]


@pytest.fixture()
def a_file(tmp_path) -> Path:
    p = tmp_path / "a_file"
    p.write_text("in the way")
    return p


@pytest.mark.parametrize("command", [
    ["plan", "--planner", "features", "--limit", "1", "--data", "{root}", "--out", "{file}/p.jsonl"],
    ["convert", "edges", "--data", "{root}", "--out", "{file}/labels"],
    ["synth", "--scenes", "1", "--out", "{file}/sub/set"],
    ["split", "{root}", "--kind", "image", "--out", "{file}/split.json"],
    ["calibrate", "{root}", "--out", "{file}/camera.json"],
])
def test_an_output_under_a_file_is_one_line(command, synth_root, a_file, capsys):
    argv = [a.format(root=synth_root, file=a_file) for a in command]
    assert main(argv) == 2
    line = _one_line(capsys)
    assert str(a_file) in line and ("file" in line and "folder" in line), line


@pytest.mark.parametrize("err, words", [
    (errno.ENOSPC, "no space left on the device"),
    (errno.EACCES, "choose a folder you can write to"),
    (errno.EROFS, "choose a folder you can write to"),
])
def test_write_failures_are_one_line(err, words, synth_root, tmp_path, monkeypatch, capsys):
    """The predictions file cannot be written: one line naming it; the journal keeps the work."""
    import toolkit.predictions as predictions
    from toolkit.commands.plan import journal_path

    out = tmp_path / "p.jsonl"

    def fail(path, text):
        raise OSError(err, "simulated", str(path))

    monkeypatch.setattr(predictions, "atomic_write_text", fail)
    assert main(["plan", "--planner", "features", "--limit", "2", "--data", str(synth_root), "--out", str(out)]) == 2
    line = _one_line(capsys)
    assert str(out) in line and words in line
    assert len(journal_path(out).read_text().splitlines()) == 3  # the header and both scenes: kept to resume
