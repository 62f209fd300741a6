"""What an installed wheel needs, and where `hrc up` writes: the package ships its own data (the
development-certificate script) and writes its runs under the current directory, not the source tree."""

from __future__ import annotations

import argparse
import os
import re
import shutil
import subprocess
import sys
import tomllib
import zipfile
from pathlib import Path

import pytest

from common import procs
from hrc import zenohcfg
from hrc.cell import up
from hrc.cli import COMMANDS, build_parser
from tests.conftest import REPO

WHEEL_TIMEOUT_S = 600.0  # a loaded 2-core machine builds the wheel in well under this
IMAGE_SOURCES = ("pyproject.toml", "README.md", "common", "core", "recording", "sim", "services", "hrc")
"""What deploy/Dockerfile copies into its build stage: the wheel is built from these alone."""


def test_the_image_copies_every_package_the_wheel_includes() -> None:
    """A package the wheel includes but the image does not copy is missing in the containers."""
    copied = re.findall(r"^COPY (\S+) \./", (REPO / "deploy" / "Dockerfile").read_text(), flags=re.M)
    include = tomllib.loads((REPO / "pyproject.toml").read_text())["tool"]["setuptools"]["packages"]["find"]
    packages = {p.rstrip("*") for p in include["include"]}
    assert sorted(copied) == sorted(IMAGE_SOURCES)
    assert packages <= set(IMAGE_SOURCES), packages - set(IMAGE_SOURCES)
    assert packages == {d.name for d in REPO.iterdir() if (d / "__init__.py").is_file()} - {"tests", "bench"}


def test_hrc_up_writes_its_run_under_the_current_directory(tmp_path: Path, monkeypatch) -> None:
    elsewhere = tmp_path / "elsewhere"
    elsewhere.mkdir()
    monkeypatch.chdir(elsewhere)
    prepared = up.prepare(build_parser().parse_args(["up"]))
    assert not isinstance(prepared, int), "hrc up refused to prepare its run"
    run_dir, zconf, configs = prepared
    assert run_dir.parent == elsewhere / "out" and run_dir.name.startswith("run-")
    # the development certificates came from the packaged script, into the run directory
    assert (run_dir / "pki" / "ca.pem").is_file() and (run_dir / "pki" / "robot_gw.key").is_file()
    assert all(p.is_relative_to(run_dir) for p in [*zconf.values(), *configs.values()])
    assert not (REPO / "out" / run_dir.name).exists()


def test_the_cert_script_is_package_data_and_the_deploy_path_links_to_it() -> None:
    assert zenohcfg.CERT_SCRIPT.is_file()
    assert zenohcfg.CERT_SCRIPT.is_relative_to(Path(zenohcfg.__file__).parent)
    assert (REPO / "deploy" / "make-dev-certs.sh").resolve() == zenohcfg.CERT_SCRIPT.resolve()


def test_source_root_is_the_checkout_here() -> None:
    # the tests run from the source tree (editable install): children get it on their import path
    assert procs.source_root() == REPO
    assert procs.child_env(procs.source_root())["PYTHONPATH"].split(os.pathsep)[0] == str(REPO)


@pytest.mark.slow
def test_a_wheel_holds_the_cert_script_and_finds_it_installed(tmp_path: Path) -> None:
    src = tmp_path / "src"  # the image's build context, so that nothing else of the checkout helps
    src.mkdir()
    for name in IMAGE_SOURCES:
        if (REPO / name).is_dir():
            shutil.copytree(REPO / name, src / name, ignore=shutil.ignore_patterns("__pycache__"))
        else:
            shutil.copy2(REPO / name, src / name)
    wheels = tmp_path / "wheels"
    built = subprocess.run([sys.executable, "-m", "pip", "wheel", ".", "--no-deps", "--no-build-isolation",
                            "-q", "-w", str(wheels)], cwd=src, capture_output=True, text=True,
                           timeout=WHEEL_TIMEOUT_S)
    assert built.returncode == 0, built.stderr
    (wheel,) = wheels.glob("hrc_admittance-*.whl")
    with zipfile.ZipFile(wheel) as z:
        info = z.getinfo(f"hrc/{zenohcfg.CERT_SCRIPT_DATA}")
        assert info.file_size > 0
        assert not any(n.startswith(("tests/", "bench/", "deploy/")) for n in z.namelist())
        z.extractall(tmp_path / "site")
    # installed (here: unpacked on the import path), run from another directory
    probe = ("import hrc, hrc.zenohcfg as z; from common import procs; "
             "print(hrc.__file__); print(z.CERT_SCRIPT, z.CERT_SCRIPT.is_file()); print(procs.source_root())")
    env = dict(os.environ, PYTHONPATH=str(tmp_path / "site"))
    res = subprocess.run([sys.executable, "-c", probe], cwd=tmp_path, env=env, capture_output=True, text=True,
                         timeout=WHEEL_TIMEOUT_S)
    assert res.returncode == 0, res.stderr
    hrc_file, script_line, _root = res.stdout.splitlines()
    assert Path(hrc_file).is_relative_to(tmp_path / "site")
    script, found = script_line.rsplit(" ", 1)
    assert found == "True" and Path(script).is_relative_to(tmp_path / "site")


def test_each_command_is_registered_by_the_module_that_the_cli_imports_for_it() -> None:
    """``hrc COMMAND`` imports COMMANDS[COMMAND] alone: that module must register that command,
    and the lone parser must know no other (or a tool would start without its parser)."""
    full = build_parser()
    every = next(a for a in full._actions if isinstance(a, argparse._SubParsersAction)).choices
    assert set(every) == set(COMMANDS)
    for name in COMMANDS:
        lone = build_parser(name)
        choices = next(a for a in lone._actions if isinstance(a, argparse._SubParsersAction)).choices
        assert set(choices) == {name}, name


def test_a_tool_starts_without_importing_the_rest_of_hrc() -> None:
    """``hrc monitor`` must not pay for matplotlib or the stand-ins before it answers."""
    code = ("import sys; from hrc import cli; "
            "sys.argv = ['hrc', 'monitor', '--help']\n"
            "try: cli.main()\nexcept SystemExit: pass\n"
            "heavy = ('matplotlib', 'sim.cell', 'hrc.cell.up', 'hrc.experiments.command')\n"
            "print(sorted(m for m in heavy if m in sys.modules))")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, cwd=REPO, timeout=120)
    assert out.stdout.strip().splitlines()[-1] == "[]", out.stdout + out.stderr
