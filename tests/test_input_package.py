"""The example scenes ship with the package (issue 15, item 13): run by name from any folder,
written out as a starting YAML, present in a wheel built from the checkout."""

import json
import os
import shutil
import subprocess
import sys
from pathlib import Path

import pytest

from rodcont import config
from rodcont.cli import main

ROOT = Path(__file__).parent.parent


def test_names_resolve_from_another_folder(tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    scenes = config.shipped_scenes()
    assert set(scenes) == {p.stem for p in (ROOT / "configs").glob("*.yaml")}
    for name in ("twisted_rod", "twisted_rod.yaml", "bratu"):
        src = Path(config.load(name)["_source"])  # before: "config file not found: twisted_rod"
        ref = ROOT / "configs" / Path(name).with_suffix(".yaml")
        assert src.name == ref.name and src.read_text() == ref.read_text()
    with pytest.raises(config.ConfigError, match="nor the name of a shipped scene"):
        config.load("no_such_scene")


def test_a_file_of_that_name_wins_over_the_scene(tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    (tmp_path / "bratu.yaml").write_text("problem: bratu\ncontinuation: {parameter: lambda}\n")
    assert config.load("bratu.yaml")["_source"] == "bratu.yaml"


def test_run_a_scene_by_name(tmp_path, monkeypatch, capsys):
    monkeypatch.chdir(tmp_path)
    assert main(["run", "bratu", "--set", "output.plot=false"]) == 0
    summary = json.loads((tmp_path / "out" / "bratu" / "summary.json").read_text())
    assert [p["label"] for p in summary["special_points"]][:2] == ["EP1", "LP1"]


def test_scene_lists_and_prints(tmp_path, capsys):
    assert main(["scene"]) == 0
    listed = capsys.readouterr().out.split("\n")
    assert {ln.split()[0] for ln in listed if ln} == set(config.shipped_scenes())
    assert main(["scene", "twisted_rod"]) == 0
    text = capsys.readouterr().out
    assert text == (ROOT / "configs" / "twisted_rod.yaml").read_text()
    (tmp_path / "my.yaml").write_text(text)
    assert config.load(tmp_path / "my.yaml")["problem"] == "twisted_rod"
    assert main(["scene", "nope"]) == 2
    assert "no shipped scene 'nope'" in capsys.readouterr().err


def test_pyproject_lists_every_package_and_maps_the_configs():
    tomllib = pytest.importorskip("tomllib")  # Python >= 3.11
    tool = tomllib.loads((ROOT / "pyproject.toml").read_text())["tool"]["setuptools"]
    found = {
        ".".join(p.parent.relative_to(ROOT).parts)
        for p in ROOT.glob("rodcont/**/*.py")
        if p.name == "__init__.py"
    }
    assert set(tool["packages"]) == found | {"rodcont.configs"}
    assert tool["package-dir"] == {"rodcont.configs": "configs"}
    assert tool["package-data"]["rodcont.configs"] == ["*.yaml"]


@pytest.mark.slow
def test_wheel_installed_outside_the_checkout_runs_a_scene(tmp_path):
    # ~25 s: wheel build (isolated: setuptools from the index), install, a full rod run
    src = tmp_path / "src"
    for part in ("rodcont", "configs"):
        shutil.copytree(ROOT / part, src / part, ignore=shutil.ignore_patterns("__pycache__"))
    for f in ("pyproject.toml", "README.md"):
        shutil.copy(ROOT / f, src / f)
    wheels, target, work = tmp_path / "wheels", tmp_path / "site", tmp_path / "work"
    pip = [sys.executable, "-m", "pip", "--disable-pip-version-check", "-q"]
    subprocess.run(pip + ["wheel", str(src), "--no-deps", "-w", str(wheels)], check=True)
    (wheel,) = wheels.glob("rodcont-*.whl")
    subprocess.run(pip + ["install", "--no-deps", "--target", str(target), str(wheel)], check=True)
    work.mkdir()
    env = {**os.environ, "PYTHONPATH": str(target)}  # the installed copy, not the checkout

    def rodcont(*args):
        return subprocess.run(
            [sys.executable, "-m", "rodcont.cli", *args],
            cwd=work,
            env=env,
            capture_output=True,
            text=True,
        )

    where = subprocess.run(
        [sys.executable, "-c", "import rodcont; print(rodcont.__file__)"],
        cwd=work,
        env=env,
        capture_output=True,
        text=True,
    ).stdout
    assert where.startswith(str(target))
    r = subprocess.run(
        [str(target / "bin" / "rodcont"), "scene", "twisted_rod"],
        cwd=work,
        env=env,
        capture_output=True,
        text=True,
    )  # the console script
    assert r.returncode == 0 and r.stdout == (ROOT / "configs/twisted_rod.yaml").read_text()
    (work / "my.yaml").write_text(r.stdout)
    r = rodcont("run", "twisted_rod", "--set", "output.plot=false")
    assert r.returncode == 0, r.stderr
    summary = json.loads((work / "out" / "twisted_rod" / "summary.json").read_text())
    assert summary["source"].startswith(str(target))
    assert {"BP1", "LP1", "LP2"} <= {p["label"] for p in summary["special_points"]}
    r = rodcont(
        "run", "my.yaml", "--set", "continuation.switch.at=[]", "--set", "output.plot=false"
    )
    assert r.returncode == 0, r.stderr
