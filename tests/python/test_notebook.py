"""examples/notebook_style.py runs headless, and its numbers are zhskin eval's on the files it wrote."""
import json
import os
import sys

import numpy as np
import pytest

from conftest import DEFAULT_CHARACTER, SOURCE_DIR, run
from test_pipeline import strip_timings


@pytest.fixture(scope="module")
def notebook(tmp_path_factory, forest):
    if not os.path.exists(DEFAULT_CHARACTER):
        pytest.skip("assimp-testmodels is not installed")
    out = tmp_path_factory.mktemp("notebook")
    env = dict(os.environ, MPLBACKEND="Agg")
    status, text = run([sys.executable, SOURCE_DIR / "examples" / "notebook_style.py", "--out", out], env=env)
    assert status == 0, text
    return out, json.loads((out / "numbers.json").read_text()), text


def test_it_writes_the_files_and_the_plot(notebook):
    out, numbers, text = notebook
    for name in ("BCN_Epileptic.zhbake", "BCN_Epileptic.zhmodel", "shade.npy", "numbers.json"):
        assert (out / name).stat().st_size > 0, name
    png = (out / "heldout_error.png").read_bytes()
    assert png.startswith(b"\x89PNG") and len(png) > 10000
    rgb = np.load(out / "shade.npy")
    assert rgb.shape == (2730, 3) and np.isfinite(rgb).all() and rgb.mean() > 0
    assert "held-out visibility error per frame" in text


def test_its_numbers_are_the_cli_evals(notebook, cli, forest):
    out, numbers, _ = notebook
    cli_json = out / "cli_eval.json"
    status, text = run([cli, "eval", numbers["model"], "--bake", numbers["bake"], "--env", forest, "--rays",
                        numbers["eval_rays"], "--frames", numbers["eval_frames"], "--modes", "none", "--json", cli_json])
    assert status == 0, text
    theirs = json.loads(cli_json.read_text())
    ours = dict(numbers["evaluate"])
    per_frame = ours.pop("frame_visibility_error")
    ours.pop("fig3")
    # Every number of zhskin eval's JSON, exactly (the wall times aside).
    assert strip_timings(ours) == strip_timings(theirs)
    assert theirs["heldout_frames"] == numbers["heldout_frames"]
    # The per-frame errors the notebook computed from the arrays (NumPy, float64) are evaluate's, and
    # their mean and sample standard deviation are the CLI's.
    mine = np.array(numbers["heldout_visibility_error"])
    assert np.allclose(mine, per_frame["model"], rtol=1e-9, atol=0)
    stats = theirs["methods"]["model"]["visibility_error"]
    assert mine.mean() == pytest.approx(stats["mean"], rel=1e-9)
    assert mine.std(ddof=1) == pytest.approx(stats["std"], rel=1e-9)
    for name, errors in per_frame.items():
        assert np.mean(errors) == pytest.approx(theirs["methods"][name]["visibility_error"]["mean"], rel=1e-12), name
