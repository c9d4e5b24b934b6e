"""bake, fit and evaluate from Python against the CLI on the same inputs (python/src/pipeline.cpp)."""
import _thread
import json
import struct
import threading
import time

import numpy as np
import pytest

import zhskin
from conftest import TUBE_BAKE, TUBE_FIT, run


def cli_bake_args(settings):
    args = []
    for key, value in settings.items():
        args += ["--" + key.replace("_", "-"), value]
    return args


def test_shipped_settings_are_the_defaults():
    b = zhskin.shipped_bake_settings()
    assert b["augment"] == "perturb:2000:0.3,shuffle:2000,box:2000" and b["augment_rays"] == 256
    assert b["holdout"] == "blocks:20" and b["frames"] == 120 and b["rays"] == 1024
    f = zhskin.shipped_fit_settings()
    assert (f["model"], f["targets"], f["features"], f["storage"]) == ("pose-code", "sh", "geometric", "i8")
    p = zhskin.paper_fit_settings()
    assert (p["model"], p["targets"], p["features"], p["synthetic"], p["lobes"]) == ("linear", "lobes", "axis-angle", False, 2)


def test_bake_arrays_are_views_with_the_settings_given(tube_bake, tube):
    b = tube_bake
    nf = 12 + 40  # clip frames + shuffle:20,box:20
    assert b.frame_count == nf and b.vertex_count == tube.vertex_count
    assert b.features.shape == (nf, 3 * len(b.feature_joints) + 1) and b.features.dtype == np.float64
    assert np.all(b.features[:, -1] == 1)
    assert b.visibility.shape == (nf, tube.vertex_count, 16) and b.visibility.dtype == np.float32
    assert b.visibility_cos.shape == (12, tube.vertex_count, 16)
    for name in ("features", "visibility", "visibility_cos"):
        a = getattr(b, name)
        assert np.shares_memory(a, getattr(b, name)) and not a.flags.writeable, name
    s = b.settings
    for key, value in TUBE_BAKE.items():
        assert s[key] == value, key
    assert b.animations == ["bend"] and b.feature_encoding == "axis-angle"
    assert b.frame_kinds == ["clip"] * 12 + ["shuffle"] * 20 + ["box"] * 20
    assert np.array_equal(b.frame_animations, np.zeros(nf))
    assert np.allclose(b.frame_times[:12], np.arange(12) / 12 * tube.clips[0].duration)
    assert len(b.pose(13)) == len(tube.joints)
    with pytest.raises(IndexError):
        b.pose(nf)
    h = b.holdout()
    assert h["spec"] == "every:4" and list(h["heldout"]) == [3, 7, 11]
    assert list(b.holdout("every:4")["training"]) == [f for f in range(nf) if f not in (3, 7, 11)]
    with pytest.raises(zhskin.Error, match="every:4"):  # its synthetic poses were drawn under every:4
        b.holdout("none")
    assert b.character.vertex_count == tube.vertex_count and "52 frames" in repr(b)


def test_a_view_keeps_its_bake_alive(tube):
    v = zhskin.bake(tube, frames=2, rays=32, augment="none").visibility  # the Bake object is gone
    assert v.base is not None and v.shape[0] == 2 and np.isfinite(v).all()


def test_bake_equals_the_cli_bake_byte_for_byte(tube_bake, work, cli):
    status, out = run([cli, "bake", work / "tube.zhchar", "-o", work / "cli.zhbake"] + cli_bake_args(TUBE_BAKE))
    assert status == 0, out
    data = (work / "cli.zhbake").read_bytes()
    assert (work / "tube.zhbake").read_bytes() == data  # bake.save wrote what zhskin bake writes
    # The views hold exactly the bytes of the C++ bake.
    assert data.find(tube_bake.visibility.tobytes()) > 0
    assert data.find(tube_bake.features.tobytes()) > 0
    back = zhskin.load_bake(work / "cli.zhbake")
    assert np.array_equal(back.visibility, tube_bake.visibility)
    assert np.array_equal(back.visibility_cos, tube_bake.visibility_cos)
    assert np.array_equal(back.features, tube_bake.features)
    assert zhskin.Bake.load(work / "cli.zhbake").frame_count == tube_bake.frame_count


def test_fit_equals_the_cli_fit(tube_model, work, cli):
    m = tube_model
    assert (m.kind, m.target, m.storage, m.feature_encoding) == ("pose-code", "sh", "i8", "geometric")
    status, out = run([cli, "fit", work / "tube.zhbake", "-o", work / "cli.zhmodel", "--steps", 60, "--basis", 8,
                       "--hidden", 16])
    assert status == 0, out
    ours, theirs = (work / "tube.zhmodel").read_bytes(), (work / "cli.zhmodel").read_bytes()
    cli_model = zhskin.load_model(work / "cli.zhmodel")
    # The same file but for the fit's own wall time (a double) and the checksum after it.
    at = ours.find(struct.pack("<d", m.fit_seconds))
    assert at > 0 and len(ours) == len(theirs)
    assert theirs[at:at + 8] == struct.pack("<d", cli_model.fit_seconds)
    assert ours[:at] == theirs[:at] and ours[at + 8:-8] == theirs[at + 8:-8]
    assert np.array_equal(m.coefficients, cli_model.coefficients)
    assert m.model_mb == cli_model.model_mb == len(theirs) / 1e6
    assert np.array_equal(m.heldout_frames, [3, 7, 11]) and m.holdout == "every:4"
    assert len(m.training_frames) == 12 - 3 + 40
    r = m.fit_report
    assert r["basis_captured"] > 0.5 and r["warning"] == "" and list(r["heldout_frames"]) == [3, 7, 11]
    assert cli_model.fit_report is None
    assert m.vertex_count == m.character.vertex_count and m.params_per_vertex == 16
    assert m.feature_count == len(m.features(tube_model.character.rest_pose()))
    assert "pose-code" in repr(m)


def expect_same_model_file(ours_path, theirs_path):
    """The same bytes but for the fit's own wall time (a double) and the checksum after it."""
    ours, theirs = ours_path.read_bytes(), theirs_path.read_bytes()
    a, b = zhskin.load_model(ours_path), zhskin.load_model(theirs_path)
    at = ours.find(struct.pack("<d", a.fit_seconds))
    assert at > 0 and len(ours) == len(theirs), (len(ours), len(theirs))
    assert theirs[at:at + 8] == struct.pack("<d", b.fit_seconds)
    assert ours[:at] == theirs[:at] and ours[at + 8:-8] == theirs[at + 8:-8]
    assert np.array_equal(a.coefficients, b.coefficients)


# zhskin fit and zhskin.fit run the same steps (zhskin/offline/pipeline.hpp: fit_bake) from the
# same settings (fit_settings_from): the linear model of other features than the bake's (once
# re-encoded only by the CLI) and a perturb:S hold-out (its poses once added only by the CLI).
@pytest.mark.parametrize("name, cli_args, kwargs", [
    ("linear_geometric", ["--model", "linear", "--features", "geometric"], dict(model="linear", features="geometric")),
    ("linear_perturb", ["--model", "linear", "--holdout", "perturb:0.3"], dict(model="linear", holdout="perturb:0.3")),
    ("code_perturb", ["--holdout", "perturb:0.3", "--synthetic", "false", "--steps", 40, "--basis", 6, "--hidden", 12],
     dict(holdout="perturb:0.3", synthetic=False, steps=40, basis=6, hidden=[12])),
])
def test_fit_agrees_with_the_cli_bit_for_bit(tube, tube_bake, work, cli, name, cli_args, kwargs):
    bake, bake_file = tube_bake, work / "tube.zhbake"
    if "perturb" in name:  # blocks:20's held-out frames are perturbed: a bake of 40 frames has some
        bake_file = work / "perturb.zhbake"
        if not bake_file.exists():
            zhskin.bake(tube, frames=40, rays=32, augment="none").save(bake_file)
        bake = zhskin.load_bake(bake_file)
    zhskin.fit(bake, threads=1, **kwargs).save(work / ("py_" + name + ".zhmodel"))
    status, out = run([cli, "fit", bake_file, "-o", work / ("cli_" + name + ".zhmodel"), "--threads", 1] + cli_args)
    assert status == 0, out
    expect_same_model_file(work / ("py_" + name + ".zhmodel"), work / ("cli_" + name + ".zhmodel"))
    m = zhskin.load_model(work / ("cli_" + name + ".zhmodel"))
    if "features" in kwargs:
        assert m.feature_encoding == "geometric"
    if "holdout" in kwargs:
        assert m.holdout == "perturb:0.3"


def test_model_mb_before_saving_is_the_file_size(tube_bake, work):
    m = zhskin.fit(tube_bake, model="linear", lobes=1, storage="f16")
    mb = m.model_mb  # measured by writing the file once
    m.save(work / "linear.zhmodel")
    assert mb == (work / "linear.zhmodel").stat().st_size / 1e6
    assert (m.kind, m.target, m.lobes, m.storage, m.feature_encoding) == ("linear", "lobes", 1, "f16", "axis-angle")
    assert len(m.training_frames) == 9  # the paper's model: the clip frames alone
    m2 = zhskin.Model.load(work / "linear.zhmodel")
    assert np.array_equal(m2.coefficients, m.coefficients) and m2.model_mb == mb


def test_fit_options_and_their_errors(tube_bake):
    m = zhskin.fit(tube_bake, targets="lobes", lobes=2, storage="f32", features="axis-angle", synthetic=False,
                   holdout="every:3", seed=3, joints="chain", steps=10, batch=16, learning_rate=1e-3)
    assert (m.target, m.storage, m.holdout, m.feature_encoding) == ("lobes", "f32", "every:3", "axis-angle")
    assert m.kind == "pose-code" and len(m.training_frames) == 8
    k = zhskin.fit(tube_bake, code="kernel", basis=4)
    assert k.kind == "pose-code" and k.fit_report["code_error"] >= 0
    for kwargs, message in [(dict(model="cubic"), "cubic"), (dict(targets="x"), "targets"), (dict(storage="f8"), "f8"),
                            (dict(lobes=4), "lobes"), (dict(hidden=[]), "hidden"), (dict(holdout="most"), "most"),
                            (dict(features="euler"), "euler"), (dict(code="tree"), "tree"),
                            (dict(joints="all"), "all"), (dict(learning_rate=2.0), "learning_rate")]:
        with pytest.raises(zhskin.Error, match=message):
            zhskin.fit(tube_bake, **kwargs)
    with pytest.raises(zhskin.Error, match="augment"):
        zhskin.bake(tube_bake.character, augment="twirl:3")
    with pytest.raises(zhskin.Error):
        zhskin.bake(tube_bake.character, rays=7)


def test_model_predictions_match_the_bake_layout(tube_model, tube_bake):
    frames = [3, 7]
    pred = tube_model.predict_sh(tube_bake, frames)
    assert pred.shape == (2, tube_bake.vertex_count, 16) and pred.dtype == np.float32
    pose = tube_bake.pose(7)
    assert np.array_equal(tube_model.synthesize_sh(pose), pred[1])
    assert np.array_equal(tube_model.synthesize_sh(tube_model.features(pose)), pred[1])
    with pytest.raises(IndexError):
        tube_model.predict_sh(tube_bake, [999])
    with pytest.raises(zhskin.Error):
        tube_model.synthesize_sh([1.0, 2.0])
    with pytest.raises(zhskin.Error, match="joints"):
        tube_model.features(zhskin.Pose(pose.array()[:1]))


def strip_timings(report):
    """The eval JSON without its wall times (which differ from run to run)."""
    report = json.loads(json.dumps(report))
    for key in ("seconds", "refit_seconds"):
        report.pop(key)
    report["ground_truth"].pop("seconds")
    modes = report.get("shading_modes", {})
    for key in ("costs", "seconds"):
        modes.pop(key, None)
    for per_map in modes.get("maps", {}).values():
        for key in ("truth_seconds", "prefilter_seconds"):
            per_map.pop(key)
    return report


def test_evaluate_equals_the_cli_eval(tube_model, tube_bake, work, cli, forest):
    report = zhskin.evaluate(tube_model, tube_bake, env=forest, rays=32, frames=2, modes=[forest])
    status, out = run([cli, "eval", work / "tube.zhmodel", "--bake", work / "tube.zhbake", "--env", forest,
                       "--rays", 32, "--frames", 2, "--modes", forest, "--json", work / "tube_eval.json"])
    assert status == 0, out
    theirs = json.loads((work / "tube_eval.json").read_text())
    per_frame, fig3 = report.pop("frame_visibility_error"), report.pop("fig3")
    assert list(report) == list(theirs)  # the same keys in the same order
    assert strip_timings(report) == strip_timings(theirs)  # every number exactly
    assert set(per_frame) == set(theirs["methods"])
    for name, errors in per_frame.items():
        assert len(errors) == len(theirs["heldout_frames"])
        assert np.mean(errors) == pytest.approx(theirs["methods"][name]["visibility_error"]["mean"], rel=1e-12)
    assert len(fig3["plain"]) == len(fig3["heldout"]) == 12
    with pytest.raises(zhskin.Error, match="frames"):
        zhskin.evaluate(tube_model, tube_bake, frames=0)
    with pytest.raises(zhskin.Error, match="no-map.exr"):
        zhskin.evaluate(tube_model, tube_bake, env="no-map.exr")


def test_long_calls_release_the_gil(tube):
    done = threading.Event()
    result = {}

    def bake():
        result["bake"] = zhskin.bake(tube, frames=100, rays=1024, augment="none")
        done.set()

    worker = threading.Thread(target=bake)
    start = time.perf_counter()
    worker.start()
    ticks = 0
    while not done.is_set():
        ticks += 1
        time.sleep(0.001)
    worker.join()
    elapsed = time.perf_counter() - start
    assert result["bake"].frame_count == 100
    # Holding the GIL, the bake would leave this thread no ticks while it ran.
    assert ticks >= 10, (ticks, elapsed)


def test_ctrl_c_stops_a_bake(tube):
    timer = threading.Timer(0.3, _thread.interrupt_main)  # as Ctrl-C, or a notebook's interrupt
    start = time.perf_counter()
    timer.start()
    with pytest.raises(KeyboardInterrupt):
        zhskin.bake(tube, frames=5000, rays=1024, augment="none")  # minutes, were it not stopped
    timer.join()
    assert time.perf_counter() - start < 60


def test_progress_bars_only_when_asked(tube, tube_bake, capfd):
    zhskin.bake(tube, frames=2, rays=32, augment="none")
    zhskin.fit(tube_bake, steps=5, basis=4, hidden=[4])
    out, err = capfd.readouterr()
    assert out == "" and err == ""
    zhskin.bake(tube, frames=2, rays=32, augment="none", progress=True, threads=1)
    out, err = capfd.readouterr()
    assert "bake" in err and out == ""
