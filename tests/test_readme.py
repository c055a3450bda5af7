"""The README's examples run as documented: its library example finds the Bratu fold, every
YAML block of the README and docs/*.md is a valid config (the complete ones run), and every
`rodcont run` line names a config that exists and validates with its overrides."""

import re
import shlex
from pathlib import Path

import pytest

from rodcont import config, runner
from rodcont.problems import bratu

ROOT = Path(__file__).parent.parent
DOCS = [ROOT / "README.md", *sorted((ROOT / "docs").glob("*.md"))]


def _fenced(text: str) -> list[tuple[str, str]]:
    """(language, body) of every fenced block."""
    out, lang, body = [], None, []
    for line in text.splitlines():
        if line.startswith("```"):
            if lang is None:
                lang, body = line[3:].strip(), []
            else:
                out.append((lang, "\n".join(body) + "\n"))
                lang = None
        elif lang is not None:
            body.append(line)
    return out


def _blocks(lang: str) -> list[tuple[str, str]]:
    return [(p.name, b) for p in DOCS for la, b in _fenced(p.read_text()) if la == lang]


def test_readme_python_blocks_run(capsys):
    blocks = [b for doc, b in _blocks("python") if doc == "README.md"]
    assert blocks
    for code in blocks:
        exec(compile(code, "README.md", "exec"), {})
    out = capsys.readouterr().out
    lam = float(re.search(r"'LP1', ([0-9.]+)", out).group(1))
    assert abs(lam - bratu.fold_lambda()) < 1e-9


YAML = _blocks("yaml")


def test_there_are_yaml_blocks():
    assert YAML  # the README documents its config format with one


@pytest.mark.parametrize("doc,block", YAML, ids=[f"{d}:{i}" for i, (d, _) in enumerate(YAML)])
def test_every_yaml_block_is_a_valid_config_and_runs(doc, block, tmp_path):
    # the README's block has `tolerance: 1e-8`, a string for YAML 1.1 (failed before the fix)
    cfg = config.validate(config.read_yaml(block))
    prob = runner.build_problem(cfg)
    runner.settings_from(cfg, prob)
    if cfg["problem"] == "bratu":  # complete and quick (0.1 s): run it as written
        cfg["output"]["plot"] = False
        summary = runner.run(cfg, tmp_path)
        lp = [p for p in summary["special_points"] if p["type"] == "LP"]
        assert abs(lp[0]["parameters"]["lambda"] - bratu.fold_lambda()) < 1e-9


def _run_lines() -> list[str]:
    lines = []
    for lang in ("bash", ""):
        for _, block in _blocks(lang):
            block = block.replace("\\\n", " ")  # shell line continuations
            lines += [ln.split("#")[0].strip() for ln in block.splitlines() if "rodcont run " in ln]
    return [ln[ln.index("rodcont run ") :] for ln in lines]


def test_every_rodcont_run_line_names_a_valid_config():
    lines = _run_lines()
    assert any("configs/twisted_rod.yaml" in ln for ln in lines)
    for line in lines:
        args = shlex.split(line)[2:]
        target = args[0]
        if target.isupper() or target.startswith("CONFIG"):  # a placeholder (CONFIG.yaml)
            continue
        sets = [args[i + 1] for i, a in enumerate(args) if a == "--set"]
        path = ROOT / target if (ROOT / target).is_file() else target  # a file or a scene
        cfg = config.load(path, sets)
        runner.settings_from(cfg, runner.build_problem(cfg))
