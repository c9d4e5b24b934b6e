"""The module's surface: every public binding is exercised by these tests, the README's Python
example is examples/shade_pose.py verbatim and runs, the benchmark script runs, and the package
installs with `cmake --install`."""
import os
import pathlib
import re
import subprocess
import sys

import numpy as np
import pytest

import zhskin
from conftest import DEFAULT_CHARACTER, SOURCE_DIR, run

HERE = pathlib.Path(__file__).resolve().parent

API = {"Bake", "Brdf", "Character", "Clip", "Error", "Model", "Pose", "ShadeEngine", "bake", "bending_tube",
       "diffuse_brdf", "evaluate", "fit", "framing_eye", "load_bake", "load_character", "load_environment",
       "load_model", "paper_fit_settings", "parse_brdf", "phong_brdf", "phong_operator", "project_environment",
       "sh_eval", "shipped_bake_settings", "shipped_fit_settings", "translucency_brdf"}


def public_names():
    names = {n for n in dir(zhskin) if not n.startswith("_")}
    for cls in (getattr(zhskin, n) for n in sorted(names)):
        if isinstance(cls, type) and not issubclass(cls, BaseException):
            names |= {f"{cls.__name__}.{a}" for a in vars(cls) if not a.startswith("_")}
    return names


def test_the_api_is_the_documented_one():
    assert {n for n in dir(zhskin) if not n.startswith("_")} == API
    assert issubclass(zhskin.Error, RuntimeError) and zhskin.Error.__module__ == "zhskin"
    assert re.fullmatch(r"\d+\.\d+\.\d+", zhskin.__version__)
    docs = (SOURCE_DIR / "docs" / "python.md").read_text()
    for name in sorted(public_names()):
        assert f"`{name.split('.')[-1]}" in docs, f"docs/python.md does not mention {name}"


def test_every_binding_is_called_by_a_test():
    text = "".join(p.read_text() for p in HERE.glob("*.py") if p.name != "test_api.py")
    text += (SOURCE_DIR / "examples" / "notebook_style.py").read_text()
    missing = []
    for name in sorted(public_names()):
        leaf = name.split(".")[-1]
        if not re.search(r"(\.|\b)" + re.escape(leaf) + r"\b", text):
            missing.append(name)
    assert not missing, f"not exercised by tests/python: {missing}"


def test_the_readme_shows_the_python_example_verbatim_and_it_runs(forest):
    example = (SOURCE_DIR / "examples" / "shade_pose.py").read_text()
    readme = (SOURCE_DIR / "README.md").read_text()
    assert "```python\n" + example + "```" in readme, "README.md must hold examples/shade_pose.py verbatim"
    if not os.path.exists(DEFAULT_CHARACTER):
        pytest.skip("assimp-testmodels is not installed")
    status, out = run([sys.executable, SOURCE_DIR / "examples" / "shade_pose.py"])
    assert status == 0, out
    m = re.match(r"(\d+) vertices shaded; vertex 0: (\S+) (\S+) (\S+); visibility \(224, 2730, 16\), model (\S+) MB",
                 out)
    assert m, out
    assert int(m.group(1)) == 2730
    rgb = np.array([float(m.group(i)) for i in (2, 3, 4)])
    assert np.isfinite(rgb).all() and rgb.sum() > 0


def test_the_benchmark_script_runs(tube_model, work):
    status, out = run([sys.executable, HERE / "bench_shade.py", "--model", work / "tube.zhmodel", "--calls", 3,
                       "--rounds", 1, "--json", work / "bench.json"])
    assert status == 0, out
    assert "ratio" in out and (work / "bench.json").exists()


def test_cmake_install_gives_an_importable_package(tmp_path):
    binary_dir = pathlib.Path(zhskin.__file__).resolve().parents[2]  # build/python/zhskin/__init__.py
    if not (binary_dir / "CMakeCache.txt").exists():
        pytest.skip("not run from a build tree")
    prefix = tmp_path / "prefix"
    status, out = run(["cmake", "--install", binary_dir, "--prefix", prefix])
    assert status == 0, out
    packages = [p.parent for p in prefix.glob("lib*/python3*/site-packages/zhskin/__init__.py")]
    assert len(packages) == 1, out
    env = {k: v for k, v in os.environ.items() if k not in ("PYTHONPATH", "LD_LIBRARY_PATH")}
    env["PYTHONPATH"] = str(packages[0].parent)
    code = ("import zhskin, sys; print(zhskin.__file__); "
            "print(zhskin.phong_operator(1)[0, 0], zhskin.bending_tube().vertex_count)")
    r = subprocess.run([sys.executable, "-c", code], env=env, cwd=tmp_path, capture_output=True, text=True)
    assert r.returncode == 0, r.stderr
    assert r.stdout.startswith(str(packages[0])), r.stdout
    assert float(r.stdout.split()[1]) == pytest.approx(1 / (4 * np.pi))
