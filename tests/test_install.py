"""A non-editable install runs the commands: the wheel carries conf/, the players and the shipped imitator."""

from __future__ import annotations

import json
import subprocess
import sys
import zipfile
from pathlib import Path

import pytest

from tests.conftest import REPO

pytestmark = pytest.mark.slow


@pytest.fixture(scope="module")
def wheel(tmp_path_factory) -> Path:
    pytest.importorskip("setuptools")
    out = tmp_path_factory.mktemp("wheel")
    # No build isolation: the build needs only setuptools, already here, and no network.
    subprocess.run([sys.executable, "-m", "pip", "wheel", "--quiet", "--no-deps", "--no-build-isolation",
                    str(REPO), "-w", str(out)], check=True, capture_output=True, text=True)
    return next(out.glob("bc_lightning-*.whl"))


def test_the_wheel_carries_every_config_and_embedded_file(wheel):
    names = set(zipfile.ZipFile(wheel).namelist())
    confs = {f"bc_lightning/conf/{p.relative_to(REPO / 'conf').as_posix()}" for p in (REPO / "conf").rglob("*.yaml")}
    assert confs and confs <= names, sorted(confs - names)[:5]
    for d in ("bc_lightning/players/embedded", "bc_lightning/models/embedded"):
        here = {f"{d}/{p.name}" for p in (REPO / d).iterdir()}
        assert here and here <= names, sorted(here - names)[:5]


def test_a_non_editable_install_trains_from_another_folder(wheel, tmp_path):
    """pip install <wheel> into a fresh environment, then `python -m bc_lightning.train
    experiment=quick` in an empty folder: the configs come from the installed package."""
    venv = tmp_path / "venv"
    # The installed dependencies are reused (system site packages); bc_lightning itself comes from the wheel.
    subprocess.run([sys.executable, "-m", "venv", "--system-site-packages", str(venv)], check=True)
    py = venv / "bin" / "python"
    subprocess.run([str(py), "-m", "pip", "install", "--quiet", "--no-deps", str(wheel)], check=True,
                   capture_output=True)
    work = tmp_path / "elsewhere"
    work.mkdir()
    where = subprocess.run([str(py), "-c", "import bc_lightning; print(bc_lightning.conf_dir())"], cwd=work,
                           check=True, capture_output=True, text=True).stdout.strip()
    assert where.startswith(str(venv)), where
    run = subprocess.run([str(py), "-m", "bc_lightning.train", "experiment=quick", f"paths.cache_dir={tmp_path / 'cache'}",
                          "hydra.run.dir=run", "callbacks.progress_bar=null"], cwd=work, capture_output=True, text=True,
                         env={"PATH": "/usr/bin:/bin", "OMP_NUM_THREADS": "1", "HOME": str(tmp_path)})
    assert run.returncode == 0, run.stderr[-2000:]
    res = json.loads((work / "run" / "results.json").read_text())
    assert res["format_version"] == 1 and res["interpolatory"]["episodes"] == 6
