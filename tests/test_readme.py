"""The README's library example runs and finds the Bratu fold."""

import re
from pathlib import Path

from rodcont.problems import bratu


def test_readme_python_blocks_run(capsys):
    text = (Path(__file__).parent.parent / "README.md").read_text()
    blocks = re.findall(r"```python\n(.*?)```", text, re.S)
    assert blocks
    for code in blocks:
        exec(compile(code, "README.md", "exec"), {})
    out = capsys.readouterr().out
    lam = float(re.search(r"'LP1', ([0-9.]+)", out).group(1))
    assert abs(lam - bratu.fold_lambda()) < 1e-9
