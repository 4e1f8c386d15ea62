"""The README's example runs as printed (issue 8: README shows a 15-line example)."""

from __future__ import annotations

import re
from pathlib import Path

README = Path(__file__).resolve().parents[1] / "README.md"


def test_readme_example_runs(capsys):
    text = README.read_text()
    blocks = re.findall(r"```python\n(.*?)```", text, flags=re.S)
    assert blocks, "README has no python example"
    code = blocks[0]
    assert len(code.strip().splitlines()) <= 16
    exec(compile(code, str(README), "exec"), {})
    out = capsys.readouterr().out
    assert "certified True" in out
