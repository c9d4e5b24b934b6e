"""Shared fixtures of the Python module's tests (tests/python, run by ctest: python_test_*).

ctest sets PYTHONPATH to the build tree's package (build/python), ZHSKIN_CLI to the zhskin
executable and ZHSKIN_SOURCE_DIR to the repository; run by hand:
  PYTHONPATH=build/python ZHSKIN_CLI=build/zhskin /usr/bin/python3 -m pytest tests/python
"""
import os
import pathlib
import subprocess

import pytest

import zhskin

SOURCE_DIR = pathlib.Path(os.environ.get("ZHSKIN_SOURCE_DIR", pathlib.Path(__file__).resolve().parents[2]))
DEFAULT_CHARACTER = "/usr/share/assimp/models/X/BCN_Epileptic.X"
FOREST = "/usr/share/blender/datafiles/studiolights/world/forest.exr"

# The small tube settings every pipeline test shares (a bake and fit of a few seconds).
TUBE = dict(segments=10, rings=8)
TUBE_BAKE = dict(frames=12, rays=64, augment="shuffle:20,box:20", augment_rays=32, holdout="every:4")
TUBE_FIT = dict(steps=60, basis=8, hidden=[16])


def run(args, **kw):
    """Runs a command; returns (status, stdout + stderr)."""
    r = subprocess.run([str(a) for a in args], capture_output=True, text=True, **kw)
    return r.returncode, r.stdout + r.stderr


@pytest.fixture(scope="session")
def cli():
    path = os.environ.get("ZHSKIN_CLI") or str(SOURCE_DIR / "build" / "zhskin")
    if not os.path.exists(path):
        pytest.skip("the zhskin executable is not built")
    return path


@pytest.fixture(scope="session")
def forest():
    if not os.path.exists(FOREST):
        pytest.skip("blender-data is not installed")
    return FOREST


@pytest.fixture(scope="session")
def default_character():
    if not os.path.exists(DEFAULT_CHARACTER):
        pytest.skip("assimp-testmodels is not installed")
    return zhskin.load_character(DEFAULT_CHARACTER)


@pytest.fixture(scope="session")
def work(tmp_path_factory):
    return tmp_path_factory.mktemp("zhskin")


@pytest.fixture(scope="session")
def tube(work):
    c = zhskin.bending_tube(**TUBE)
    c.save(work / "tube.zhchar")
    return c


@pytest.fixture(scope="session")
def tube_bake(tube, work):
    b = zhskin.bake(tube, **TUBE_BAKE)
    b.save(work / "tube.zhbake")
    return b


@pytest.fixture(scope="session")
def tube_model(tube_bake, work):
    m = zhskin.fit(tube_bake, **TUBE_FIT)
    m.save(work / "tube.zhmodel")
    return m
