"""Characters, clips and poses from Python (python/src/character.cpp)."""
import numpy as np
import pytest

import zhskin
from conftest import DEFAULT_CHARACTER


def test_load_character_any_assimp_file(default_character):
    c = default_character
    assert isinstance(c, zhskin.Character) and all(isinstance(k, zhskin.Clip) for k in c.clips)
    assert c.name == "BCN_Epileptic"
    assert c.vertex_count == 2730  # welded (docs/characters.md)
    assert c.rest_positions.shape == (2730, 3) and c.rest_positions.dtype == np.float32
    assert c.rest_normals.shape == (2730, 3)
    assert c.triangles.shape == (c.triangle_count, 3) and c.triangles.dtype == np.uint32
    assert c.triangles.max() < c.vertex_count
    assert np.allclose(np.linalg.norm(c.rest_normals, axis=1), 1, atol=1e-4)
    assert len(c.joints) == len(c.joint_parents) and c.joint_parents[0] == -1
    assert all(p < j for j, p in enumerate(c.joint_parents))
    assert set(c.moving_joints) <= set(range(len(c.joints)))
    assert [k.name for k in c.clips] == ["Epileptisch"]
    clip = c.clip("Epileptisch")
    assert clip.duration > 0 and clip.key_count > 0 and clip.ticks_per_second > 0
    assert "Epileptisch" in repr(clip) and "2730 vertices" in repr(c)


def test_arrays_are_read_only_views_of_the_character(default_character):
    c = default_character
    a, b = c.rest_positions, c.rest_positions
    assert np.shares_memory(a, b)  # no copy: the character's own memory
    assert not a.flags.writeable
    with pytest.raises(ValueError):
        a[0, 0] = 1


def test_sample_clip_by_name_index_and_clip(default_character):
    c = default_character
    t = 0.4 * c.clips[0].duration
    by_name = c.sample_clip("Epileptisch", t)
    assert len(by_name) == len(c.joints)
    for other in (c.sample_clip(0, t), c.sample_clip(-1, t), c.sample_clip(c.clips[0], t)):
        assert np.array_equal(other.array(), by_name.array())
    assert not np.array_equal(c.sample_clip(0, 0.0).array(), by_name.array())
    assert len(c.rest_pose()) == len(c.joints)
    with pytest.raises(zhskin.Error, match="Epileptisch"):  # the names that exist
        c.sample_clip("walk", 0.0)
    with pytest.raises(IndexError):
        c.sample_clip(3, 0.0)


def test_pose_arrays_round_trip(default_character):
    pose = default_character.sample_clip(0, 1.0)
    a = pose.array()
    assert a.shape == (len(pose), 10)
    assert np.array_equal(zhskin.Pose(a).array(), a)
    assert np.array_equal(pose.translations, a[:, 0:3])
    assert np.array_equal(pose.rotations, a[:, 3:7])
    assert np.allclose(np.linalg.norm(pose.rotations, axis=1), 1)
    assert np.array_equal(pose.scales, a[:, 7:10])
    assert np.array_equal(pose.copy().array(), a)
    assert "joints" in repr(pose)
    bad = a.copy()
    bad[2, 3:7] = [0, 0, 0, 2]
    with pytest.raises(zhskin.Error, match="joint 2"):
        zhskin.Pose(bad)
    with pytest.raises(zhskin.Error, match="10"):
        zhskin.Pose(np.zeros((3, 7)))


def test_character_file_round_trip_and_sub_clips(tube, work):
    assert tube.vertex_count > 0 and [k.name for k in tube.clips] == ["bend"]
    path = work / "tube_copy.zhchar"
    tube.save(path)
    back = zhskin.load_character(str(path), clips=["half=bend:0-0.5"])
    assert back.vertex_count == tube.vertex_count
    assert np.array_equal(back.rest_positions, tube.rest_positions)
    assert np.array_equal(back.triangles, tube.triangles)
    assert [k.name for k in back.clips] == ["bend", "half"]
    assert back.clip("half").duration == pytest.approx(0.5)
    back.add_clip("end=bend:0.5-1")
    assert back.clips[-1].name == "end"
    with pytest.raises(zhskin.Error, match="nope"):
        back.add_clip("x=nope:0-1")


def test_a_bad_file_raises_zhskin_error_naming_it(work):
    missing = work / "missing.X"
    with pytest.raises(zhskin.Error, match="missing.X: does not exist") as e:
        zhskin.load_character(missing)  # a pathlib.Path works as a str
    assert isinstance(e.value, RuntimeError)
    corrupt = work / "corrupt.zhchar"
    with open(DEFAULT_CHARACTER, "rb") as f:
        data = f.read(64)
    corrupt.write_bytes(b"ZHSKCHAR" + data)
    with pytest.raises(zhskin.Error, match="corrupt.zhchar"):
        zhskin.load_character(str(corrupt))
    for load in (zhskin.load_bake, zhskin.load_model, zhskin.Bake.load, zhskin.Model.load,
                 zhskin.load_environment, zhskin.project_environment):
        with pytest.raises(zhskin.Error, match="corrupt.zhchar"):
            load(str(corrupt))


def test_subdivided_keeps_the_surface_and_the_first_vertices(default_character, work):
    c = default_character
    s = c.subdivided(1)
    assert s.vertex_count == 10578 and c.vertex_count == 2730  # the scale issue's sizes (issue 34)
    assert np.array_equal(s.rest_positions[:c.vertex_count], c.rest_positions)
    assert s.triangles.shape[0] == 4 * c.triangles.shape[0]
    s.save(work / "subdivided.zhchar")
    assert zhskin.load_character(work / "subdivided.zhchar").vertex_count == 10578
    with pytest.raises(zhskin.Error, match="levels"):
        c.subdivided(-1)
