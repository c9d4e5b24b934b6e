"""Every Python save (Character, Bake, Model) through the outputs' rules (issue 33;
docs/robustness.md, "Outputs that are not files"): written through to a FIFO and /dev/null,
/dev/full a clear error, a link's target written and the link kept, a dangling link, a link
to a directory and a directory refused naming the path, no temporary left behind."""
import math
import os
import stat
import threading

import pytest

import zhskin

MAGIC = {"character": b"ZHSKCHAR", "bake": b"ZHSKBAKE", "model": b"ZHSKMODL"}


@pytest.fixture(scope="module")
def savers(tube, tube_bake, tube_model):
    return {"character": tube, "bake": tube_bake, "model": tube_model}


def device_intact(path, major, minor):
    """True when path is still the character device; puts it back (as root) when not."""
    st = os.lstat(path)
    if stat.S_ISCHR(st.st_mode) and os.major(st.st_rdev) == major and os.minor(st.st_rdev) == minor:
        return True
    if os.geteuid() == 0:
        os.unlink(path)
        os.mknod(path, 0o666 | stat.S_IFCHR, os.makedev(major, minor))
        os.chmod(path, 0o666)
    return False


def no_temporaries(directory):
    return [p for p in os.listdir(directory) if ".tmp." in p] == []


@pytest.mark.parametrize("kind", ["character", "bake", "model"])
def test_dev_null_discards_and_stays_a_device(savers, kind):
    savers[kind].save("/dev/null")
    assert device_intact("/dev/null", 1, 3)


@pytest.mark.parametrize("kind", ["character", "bake", "model"])
def test_dev_full_is_a_clear_error(savers, kind):
    with pytest.raises(zhskin.Error, match=r"^/dev/full: write failed: No space left on device$"):
        savers[kind].save("/dev/full")
    assert device_intact("/dev/full", 1, 7)


@pytest.mark.parametrize("kind", ["character", "bake", "model"])
def test_fifo_streams_to_its_reader(savers, kind, tmp_path):
    fifo = tmp_path / (kind + ".fifo")
    os.mkfifo(fifo)
    got = bytearray()

    def read():
        with open(fifo, "rb") as f:
            got.extend(f.read())

    reader = threading.Thread(target=read)
    reader.start()
    try:
        savers[kind].save(fifo)
    finally:
        try:  # a reader still waiting for a writer is let go
            os.close(os.open(fifo, os.O_WRONLY | os.O_NONBLOCK))
        except OSError:
            pass
        reader.join(60)
    assert bytes(got[:8]) == MAGIC[kind]
    assert stat.S_ISFIFO(os.lstat(fifo).st_mode)


@pytest.mark.parametrize("kind", ["character", "bake", "model"])
def test_link_to_a_file_writes_its_target(savers, kind, tmp_path):
    (tmp_path / "t").mkdir()
    real = tmp_path / "t" / "real"
    real.write_bytes(b"old")
    link = tmp_path / "link"
    link.symlink_to("t/real")
    savers[kind].save(link)
    assert link.is_symlink() and os.readlink(link) == "t/real"
    assert real.read_bytes()[:8] == MAGIC[kind]
    assert no_temporaries(tmp_path) and no_temporaries(tmp_path / "t")


@pytest.mark.parametrize("kind", ["character", "bake", "model"])
def test_refused_outputs_name_the_path(savers, kind, tmp_path):
    (tmp_path / "dir").mkdir()
    (tmp_path / "to_dir").symlink_to(tmp_path / "dir")
    (tmp_path / "dangling").symlink_to(tmp_path / "nowhere")
    cases = {
        tmp_path / "dir": "is a directory",
        tmp_path / "to_dir": "is a directory (a symbolic link to %s)" % (tmp_path / "dir"),
        tmp_path / "dangling": "a dangling symbolic link (to %s)" % (tmp_path / "nowhere"),
        tmp_path / "missing" / "out": "directory %s does not exist" % (tmp_path / "missing"),
    }
    for path, problem in cases.items():
        with pytest.raises(zhskin.Error) as e:
            savers[kind].save(path)
        assert str(e.value).startswith(str(path) + ": ") and problem in str(e.value), str(e.value)
    assert not (tmp_path / "nowhere").exists()
    assert os.listdir(tmp_path / "dir") == [] and no_temporaries(tmp_path)


def test_sample_clip_refuses_a_time_that_is_not_finite(tube):
    for t in (math.nan, math.inf, -math.inf):
        with pytest.raises(zhskin.Error, match="not finite"):
            tube.sample_clip(0, t)
    tube.sample_clip(0, 0.0)  # a finite time still samples
