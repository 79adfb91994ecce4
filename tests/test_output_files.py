"""granchain.output_files, the one temporary-name-and-rename helper every output goes through
(issue 22 item 5): a file or a folder is there whole or not at all, and an OSError names the
file the user asked for. The real full disk is tests/test_full_disk.py."""

from __future__ import annotations

import errno
import os
from pathlib import Path

import h5py
import numpy as np
import pytest

from granchain import output_files
from granchain.output_files import folder, hdf5_file, replaced, replaced_folder, write_bytes


def _full(*args, **kwargs):
    raise OSError(errno.ENOSPC, os.strerror(errno.ENOSPC))  # a failed write names no file


def test_a_failed_file_leaves_the_old_one_and_names_itself(tmp_path):
    """issue 22 item 5: a write that fails inside ``replaced`` (a full disk, no file named)
    leaves the earlier file byte for byte and no temporary, and its OSError names the file
    asked for; a write that ends replaces the file whole."""
    dest = tmp_path / "t.csv"
    dest.write_text("old\n")
    with pytest.raises(OSError) as caught, replaced(dest) as tmp:
        assert tmp.parent == tmp_path and tmp.suffix == ".csv" and tmp != dest
        tmp.write_text("half")
        _full()
    assert (caught.value.errno, caught.value.filename) == (errno.ENOSPC, str(dest))
    assert dest.read_text() == "old\n" and os.listdir(tmp_path) == ["t.csv"]
    with pytest.raises(KeyboardInterrupt), replaced(dest) as tmp:
        tmp.write_text("half")
        raise KeyboardInterrupt
    assert dest.read_text() == "old\n" and os.listdir(tmp_path) == ["t.csv"]
    with replaced(dest) as tmp:
        tmp.write_text("new\n")
    assert dest.read_text() == "new\n" and os.listdir(tmp_path) == ["t.csv"]


def test_a_device_is_written_in_place(tmp_path):
    """issue 22 item 5: a destination that is no regular file (/dev/null) is written as it
    is: no temporary beside it, no rename over the device."""
    with replaced(Path("/dev/null")) as path:
        assert path == Path("/dev/null")
        path.write_text("x")
    assert Path("/dev/null").is_char_device()


def test_hdf5_files_are_built_in_memory_and_written_by_python(tmp_path, monkeypatch):
    """issue 22 item 5: ``hdf5_file`` writes the file libhdf5 built in memory with
    os.write (it reads back as written); os.write failing (ENOSPC) is a plain OSError
    naming the file, with no temporary left and libhdf5 never involved."""
    dest = tmp_path / "f.h5"
    data = np.arange(5000.0)
    with hdf5_file(dest) as f:
        f.create_dataset("x", data=data, compression="gzip", shuffle=True)
        f.attrs["a"] = "b"
    with h5py.File(dest, "r") as f:
        np.testing.assert_array_equal(f["x"][()], data)
        assert f.attrs["a"] == "b"
    before = dest.read_bytes()
    monkeypatch.setattr(output_files.os, "write", _full)
    with pytest.raises(OSError) as caught, hdf5_file(dest) as f:
        f.create_dataset("y", data=data)
    assert (caught.value.errno, caught.value.filename) == (errno.ENOSPC, str(dest))
    assert dest.read_bytes() == before and os.listdir(tmp_path) == ["f.h5"]
    with pytest.raises(OSError):
        write_bytes(tmp_path / "g.bin", b"abc")
    assert os.listdir(tmp_path) == ["f.h5"]


def test_a_new_folder_appears_whole(tmp_path):
    """issue 22 item 5: a new output folder does not exist until its last file is written,
    then appears whole (one rename); a failure leaves no folder and no temporary; the
    temporary folder of a killed process is removed, a live one's is not."""
    dest = tmp_path / "sub" / "rep"
    with replaced_folder(dest) as stage:
        (stage / "a.csv").write_text("a")
        assert not dest.exists()
    assert sorted(os.listdir(dest)) == ["a.csv"]
    other = tmp_path / "other"
    with pytest.raises(OSError) as caught, replaced_folder(other) as stage:
        (stage / "a.csv").write_text("a")
        with output_files.named(stage / "b.png"):
            _full()
    assert caught.value.filename == str(other / "b.png")  # the file asked for
    assert sorted(os.listdir(tmp_path)) == ["sub"]
    dead = tmp_path / "sub" / ".rep.tmp-999999999"  # left by a killed process
    dead.mkdir()
    live = tmp_path / "sub" / f".rep.tmp-{os.getppid()}"  # another, still running
    live.mkdir()
    with replaced_folder(dest):
        pass
    assert sorted(os.listdir(tmp_path / "sub")) == [live.name, "rep"]


def test_an_existing_folder_keeps_what_is_not_written_again(tmp_path):
    """issue 22 item 5: into a folder that exists, the new files replace the old; the files
    the writer calls stale (an earlier report's figure this one did not draw) go; anything
    else (a plot figure, a converge folder, a store) stays; a failure changes nothing."""
    dest = tmp_path / "rep"
    (dest / "converge").mkdir(parents=True)
    (dest / "converge" / "c.csv").write_text("c")
    for name, text in (("report.md", "old"), ("old_figure.png", "o"), ("plot-x.png", "p")):
        (dest / name).write_text(text)
    stale = {"report.md", "old_figure.png"}.__contains__
    with pytest.raises(KeyboardInterrupt), replaced_folder(dest, stale) as stage:
        (stage / "report.md").write_text("new")
        raise KeyboardInterrupt
    assert (dest / "report.md").read_text() == "old" and (dest / "old_figure.png").exists()
    with replaced_folder(dest, stale) as stage:
        (stage / "report.md").write_text("new")
    assert sorted(os.listdir(dest)) == ["converge", "plot-x.png", "report.md"]
    assert (dest / "report.md").read_text() == "new"
    assert (dest / "converge" / "c.csv").read_text() == "c"
    assert sorted(os.listdir(tmp_path)) == ["rep"]


def test_a_folder_that_is_a_file_or_a_link(tmp_path):
    """issue 22 item 5: an output folder whose name is a file is refused naming it
    (ENOTDIR), the file untouched; a symlink to a folder: the folder it names is written,
    the link stays a link."""
    blocker = tmp_path / "f"
    blocker.write_text("keep")
    with pytest.raises(NotADirectoryError) as caught, replaced_folder(blocker):
        pass
    assert caught.value.filename == str(blocker) and blocker.read_text() == "keep"
    target = tmp_path / "target"
    target.mkdir()
    (tmp_path / "link").symlink_to(target)
    with replaced_folder(tmp_path / "link") as stage:
        (stage / "a.csv").write_text("a")
    assert (tmp_path / "link").is_symlink() and os.listdir(target) == ["a.csv"]


def test_a_folder_made_for_a_long_command_goes_when_it_fails_empty(tmp_path):
    """issue 22 item 5: ``folder`` (converge's): made with its parents; a failure before
    any file is written removes the folders it made, not one that was there."""
    with pytest.raises(KeyboardInterrupt), folder(tmp_path / "a" / "b"):
        raise KeyboardInterrupt
    assert os.listdir(tmp_path) == []
    with folder(tmp_path / "a" / "b") as out:
        (out / "x.png").write_text("x")
    assert (tmp_path / "a" / "b" / "x.png").exists()


def test_a_large_commit_is_split_into_shards_of_bounded_size(tmp_path, monkeypatch):
    """issue 22 item 5: a shard is built in memory, so a commit of more journal bytes than
    store.SHARD_BYTES writes several shards (here: a limit below one run's journal file,
    one shard a run); every run is then stored once, read back whole, and the journal is
    empty; `store check --salvage` writes its new store in such shards too."""
    from granchain import store as store_module
    from granchain.store import Store, check_store, journal_dir, salvage, shards_dir
    from tests.helpers_store import make_store

    monkeypatch.setattr(store_module, "SHARD_BYTES", 1)
    path = make_store(tmp_path / "s.h5", offsets_mm=(0.0,), masses_g=(14.1, 113.0, 678.0))
    assert len(list(shards_dir(path).glob("*.h5"))) == 3
    assert not journal_dir(path).exists()
    rep = check_store(path)
    assert rep.intact and len(rep.ok) == 3
    assert sorted(Store(path).run_ids()) == sorted(rep.ok)
    new = tmp_path / "salvaged.h5"
    assert salvage(path, new) == 3  # salvage's shards likewise
    assert len(list(shards_dir(new).glob("*.h5"))) == 3
    assert check_store(new).intact and sorted(Store(new).run_ids()) == sorted(rep.ok)
