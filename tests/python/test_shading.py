"""Shading, lighting, BRDFs and SH from Python against the C++ results (python/src/shading.cpp)."""
import gc

import numpy as np
import pytest

import zhskin
from conftest import run

EYE = (0.6, -2.5, 1.4)


def test_shade_equals_the_cli_shade_bit_for_bit(tube_model, work, cli, forest):
    c = tube_model.character
    engine = zhskin.ShadeEngine(tube_model)
    assert engine.vertex_count == c.vertex_count
    lighting = zhskin.project_environment(forest)
    for brdf in ("phong:16", "diffuse", "translucency:0.3"):
        rgb = engine.shade(c.sample_clip("bend", 0.7), lighting, brdf, EYE)
        assert rgb.shape == (c.vertex_count, 3) and rgb.dtype == np.float32 and rgb.flags.c_contiguous
        out = work / "shade.npy"
        status, text = run([cli, "shade", work / "tube.zhmodel", "--time", 0.7, "--env", forest, "--brdf", brdf,
                            "--camera", ",".join(map(str, EYE + (0, 0, 0.5))), "-o", out])
        assert status == 0, text
        assert np.array_equal(rgb, np.load(out)), brdf  # the same bits
        assert np.array_equal(engine.shade(c.sample_clip("bend", 0.7), lighting, brdf, EYE, parallel=False), rgb)
    no_shadows = engine.shade(c.sample_clip("bend", 0.7), lighting, "diffuse", EYE, shadows=False)
    status, text = run([cli, "shade", work / "tube.zhmodel", "--time", 0.7, "--env", forest, "--brdf", "diffuse",
                        "--no-shadows", "-o", out])
    assert status == 0, text
    assert np.array_equal(no_shadows, np.load(out))


def test_shade_crowd_is_shade_per_pose(tube_model, forest):
    c = tube_model.character
    engine = zhskin.ShadeEngine(tube_model)
    lighting = zhskin.project_environment(forest)
    poses = [c.sample_clip(0, t) for t in (0.1, 0.5, 0.9)]
    brdf = zhskin.phong_brdf(32)
    crowd = engine.shade_crowd(poses, lighting, brdf, EYE)
    assert crowd.shape == (3, c.vertex_count, 3) and crowd.dtype == np.float32
    for k, pose in enumerate(poses):
        assert np.array_equal(crowd[k], engine.shade(pose, lighting, brdf, EYE))
    assert np.array_equal(engine.shade_crowd(poses, lighting, brdf, EYE, parallel=False), crowd)


def test_the_engine_keeps_its_model_alive_and_errors(tube_bake, forest):
    model = zhskin.fit(tube_bake, steps=5, basis=4, hidden=[4])
    engine = zhskin.ShadeEngine(model)
    pose, other = tube_bake.pose(0), tube_bake.pose(6)
    del model
    gc.collect()
    lighting = zhskin.project_environment(forest)
    assert not np.array_equal(engine.shade(pose, lighting, "phong:8", EYE), engine.shade(other, lighting, "phong:8", EYE))
    with pytest.raises(zhskin.Error):
        engine.shade(pose, lighting, "phong:8", EYE, features=[0.0])  # wrong length
    with pytest.raises(zhskin.Error, match="glossy"):
        engine.shade(pose, lighting, "glossy", EYE)
    with pytest.raises(zhskin.Error):
        engine.shade(zhskin.Pose(pose.array()[:1]), lighting, "diffuse", EYE)  # one joint
    with pytest.raises(TypeError):
        engine.shade(pose, np.zeros((9, 3)), "diffuse", EYE)  # not 16 x 3
    with pytest.raises(zhskin.Error):
        engine.shade(pose, np.full((16, 3), np.nan), "diffuse", EYE)


def test_features_argument_drives_step_one(tube_model, forest):
    engine = zhskin.ShadeEngine(tube_model)
    c = tube_model.character
    a, b = c.sample_clip(0, 0.9), c.sample_clip(0, 0.1)
    lighting = zhskin.project_environment(forest)
    # Skinned at a, synthesized from b's features: differs from both unless the features decide nothing.
    mixed = engine.shade(a, lighting, "diffuse", EYE, features=list(tube_model.features(b)))
    same = engine.shade(a, lighting, "diffuse", EYE, features=list(tube_model.features(a)))
    assert np.array_equal(same, engine.shade(a, lighting, "diffuse", EYE))
    assert not np.array_equal(mixed, same)


def test_environment_and_lighting(forest, cli, work):
    status, text = run([cli, "light", forest, "-o", work / "light.png"])
    assert status == 0, text
    rows = [line.split() for line in text.splitlines() if len(line.split()) == 6 and line.split()[0].isdigit()]
    printed = np.array([[float(v) for v in row[3:]] for row in rows])  # zhskin light prints %.6f
    assert printed.shape == (16, 3)
    assert np.abs(zhskin.project_environment(forest) - printed).max() <= 5.1e-7
    env = zhskin.load_environment(forest)
    assert env.ndim == 3 and env.shape[2] == 3 and env.dtype == np.float32 and env.min() >= 0
    lighting = zhskin.project_environment(forest)
    assert lighting.shape == (16, 3) and lighting.dtype == np.float64
    assert np.array_equal(zhskin.project_environment(env), lighting)  # the path and the array agree
    constant = zhskin.project_environment(np.ones((32, 64, 3), np.float32))
    assert constant[0] == pytest.approx([np.sqrt(4 * np.pi)] * 3, rel=1e-3)  # L_00 = c sqrt(4 pi)
    assert np.abs(constant[1:]).max() < 1e-2
    with pytest.raises(zhskin.Error, match="H, W, 3"):
        zhskin.project_environment(np.ones((4, 4), np.float32))


def test_operators_and_brdfs():
    for alpha in (1, 8, 32.5):
        m = zhskin.phong_operator(alpha)
        assert m.shape == (16, 16)
        assert m[0, 0] == pytest.approx(1 / (4 * np.pi), rel=1e-12)  # METHOD.md section 9
        assert np.array_equal(m, m.T)
        assert np.count_nonzero(m) <= 44
        assert np.array_equal(zhskin.phong_brdf(alpha).operator, m)
    assert np.array_equal(zhskin.diffuse_brdf().operator, zhskin.phong_operator(1))
    with pytest.raises(zhskin.Error):
        zhskin.phong_operator(-1)
    b = zhskin.parse_brdf("phong:32")
    assert (b.mode, b.alpha, b.spec, b.view_dependent) == ("phong", 32, "phong:32", True)
    t = zhskin.translucency_brdf(0.25)
    assert (t.mode, t.tau, t.view_dependent) == ("translucency", 0.25, False)
    assert zhskin.translucency_brdf().tau == 0.5
    assert zhskin.Brdf("diffuse").mode == "diffuse" and "diffuse" in repr(zhskin.diffuse_brdf())
    with pytest.raises(zhskin.Error, match="tau|\\[0, 1\\]"):
        zhskin.translucency_brdf(2)


def test_sh_eval_is_the_methods_convention():
    y = zhskin.sh_eval([0, 0, 3])  # normalised
    assert y.shape == (16,)
    assert y[0] == pytest.approx(0.2820948, abs=1e-7)
    assert y[2] == pytest.approx(0.4886025, abs=1e-7) and y[1] == 0 and y[3] == 0
    d = np.random.default_rng(1).normal(size=(50, 3))
    Y = zhskin.sh_eval(d)
    assert Y.shape == (50, 16)
    u = d / np.linalg.norm(d, axis=1, keepdims=True)
    assert np.allclose(Y[:, 1], -0.48860251190291992 * u[:, 1])  # Condon-Shortley: y1 = -c y
    assert np.allclose(Y[:, 3], -0.48860251190291992 * u[:, 0])
    assert np.array_equal(Y[7], zhskin.sh_eval(d[7]))
    with pytest.raises(zhskin.Error, match="zero length"):
        zhskin.sh_eval([0, 0, 0])
    with pytest.raises(zhskin.Error):
        zhskin.sh_eval(np.ones((4, 2)))


def test_framing_eye_is_the_cli_shades_default_camera(tube_model, work, cli, forest):
    c = tube_model.character
    eye = zhskin.framing_eye(c)
    assert eye.shape == (3,) and np.linalg.norm(eye) > 0
    engine = zhskin.ShadeEngine(tube_model)
    rgb = engine.shade(c.sample_clip("bend", 0.3), zhskin.project_environment(forest), "phong:16", eye)
    status, text = run([cli, "shade", work / "tube.zhmodel", "--time", 0.3, "--env", forest, "-o", work / "d.npy"])
    assert status == 0, text
    assert np.array_equal(rgb, np.load(work / "d.npy"))


def test_the_cpp_timing_helper(tube_model, forest):
    engine = zhskin.ShadeEngine(tube_model)
    c = tube_model.character
    seconds = engine._time_shade(c.rest_pose(), zhskin.project_environment(forest), zhskin.diffuse_brdf(), EYE, 3)
    assert 0 < seconds < 1
    with pytest.raises(zhskin.Error):
        engine._time_shade(c.rest_pose(), zhskin.project_environment(forest), zhskin.diffuse_brdf(), EYE, 0)
