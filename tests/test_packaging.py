"""An installed (non-editable) dexrl holds every module and every Hydra config, and composes its main job."""

import os
import shutil
import subprocess
import sys
import zipfile
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]


@pytest.fixture(scope="module")
def wheel(tmp_path_factory) -> Path:
    source, out = tmp_path_factory.mktemp("source"), tmp_path_factory.mktemp("wheel")
    for name in ("pyproject.toml", "README.md"):  # a copy: building in the checkout would leave build/ there
        shutil.copy(ROOT / name, source)
    for name in ("dexrl", "conf"):
        shutil.copytree(ROOT / name, source / name, ignore=shutil.ignore_patterns("__pycache__"))
    subprocess.run([sys.executable, "-m", "pip", "wheel", "--no-deps", "--no-build-isolation", "-q", str(source),
                    "-w", str(out)], check=True, capture_output=True)
    (path,) = out.glob("dexrl-*.whl")
    return path


def test_wheel_holds_every_module_and_config(wheel):
    names = set(zipfile.ZipFile(wheel).namelist())
    modules = {p.relative_to(ROOT).as_posix() for p in (ROOT / "dexrl").rglob("*.py")}
    configs = {"dexrl/conf/" + p.relative_to(ROOT / "conf").as_posix() for p in (ROOT / "conf").rglob("*.yaml")}
    assert len(configs) > 20
    assert modules - names == set(), "modules missing from the wheel (pyproject's packages list)"
    assert configs - names == set(), "configs missing from the wheel"


def test_installed_wheel_composes_the_main_job(wheel, tmp_path):
    site = tmp_path / "site"
    zipfile.ZipFile(wheel).extractall(site)
    env = {k: v for k, v in os.environ.items() if k != "DEXRL_CONF"}
    env["PYTHONPATH"] = str(site)
    code = ("import sys, dexrl; print(dexrl.__file__); from dexrl.cli.train import main; "
            "sys.argv = ['dexrl', '--cfg', 'job', 'task=pen']; main()")
    done = subprocess.run([sys.executable, "-c", code], cwd=tmp_path, env=env, capture_output=True, text=True)
    assert done.returncode == 0, done.stderr
    first, rest = done.stdout.split("\n", 1)
    assert first.startswith(str(site)), "the test must import the wheel's dexrl, not the checkout's"
    assert "name: pen" in rest and "name: dapg_tuned" in rest


def test_dexrl_conf_points_the_commands_at_another_config_folder(tmp_path):
    """A lab's own copy of conf/ with other defaults (README: DEXRL_CONF=<dir>)."""
    conf = tmp_path / "conf"
    shutil.copytree(ROOT / "conf", conf)
    main = conf / "config.yaml"
    main.write_text(main.read_text().replace("\niterations: 100\n", "\niterations: 7\n", 1))
    (conf / "task" / "door_long.yaml").write_text((conf / "task" / "door.yaml").read_text())
    env = {**os.environ, "DEXRL_CONF": str(conf)}
    done = subprocess.run([sys.executable, "-m", "dexrl.cli.train", "--cfg", "job", "task=door_long"], cwd=ROOT,
                          env=env, capture_output=True, text=True)
    assert done.returncode == 0, done.stderr
    assert "\niterations: 7\n" in done.stdout and "name: door" in done.stdout
    unset = subprocess.run([sys.executable, "-m", "dexrl.cli.train", "--cfg", "job", "task=door_long"], cwd=ROOT,
                           env={k: v for k, v in env.items() if k != "DEXRL_CONF"}, capture_output=True, text=True)
    assert unset.returncode != 0 and "door_long" in unset.stderr  # the checkout's conf/ has no such task


def test_the_pinned_versions_satisfy_pyprojects_ranges():
    """constraints.txt (the versions docs/ were measured with) pins every dependency inside its range."""
    import tomllib

    from packaging.requirements import Requirement
    from packaging.utils import canonicalize_name

    project = tomllib.loads((ROOT / "pyproject.toml").read_text())["project"]
    pins = {}
    for line in (ROOT / "constraints.txt").read_text().splitlines():
        if line.strip() and not line.startswith("#"):
            pin = Requirement(line)
            pins[canonicalize_name(pin.name)] = next(iter(pin.specifier)).version
    wanted = [Requirement(r) for r in project["dependencies"] + project["optional-dependencies"]["test"]]
    for requirement in wanted:
        version = pins.get(canonicalize_name(requirement.name))
        assert version is not None, f"constraints.txt pins no version of {requirement.name}"
        assert requirement.specifier.contains(version), f"{requirement.name}=={version} is outside {requirement}"
