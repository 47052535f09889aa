"""Reading and writing JSON files: regular files only, bounds, whole-or-nothing writes."""

import json
import os
import stat

import pytest

from treesynth_cas.files import (MAX_DEPTH, FileError, check_writable, read_json,
                                 write_json)


def _file(tmp_path, content, name="f.json"):
    p = tmp_path / name
    p.write_bytes(content if isinstance(content, bytes) else content.encode())
    return p


@pytest.mark.parametrize("content,words", [
    (b"\xff\xfe{}", "not UTF-8 text (byte 0xff at offset 0)"),
    ("[" * 100000 + "]" * 100000, f"nests lists and objects more than {MAX_DEPTH} deep"),
    ('{"a": ' + "9" * 5000 + "}", "an integer of 5000 digits"),
    ('{"a": 1, "a": 2}', 'duplicate key "a"'),
    ("{'a': 1}", "not valid JSON: line 1 column 2"),
    ("[1, 2]", "is a JSON object, not list"),
    ("", "not valid JSON"),
])
def test_bad_json_is_one_message(tmp_path, content, words):
    p = _file(tmp_path, content)
    with pytest.raises(FileError) as info:
        read_json(p, "task file")
    assert str(info.value).startswith(str(p)) and words in str(info.value)


def test_nan_and_huge_numbers_reach_the_field_readers(tmp_path):
    data = read_json(_file(tmp_path, '{"a": NaN, "b": 1e400, "c": -Infinity}'))
    assert data["a"] != data["a"] and data["b"] == float("inf") and data["c"] == -float("inf")


@pytest.mark.parametrize("make,words", [
    (lambda d: d, "is a directory, not a regular file"),
    (lambda d: (os.mkfifo(d / "fifo"), d / "fifo")[1], "is a FIFO, not a regular file"),
    (lambda d: "/dev/zero", "is a character device, not a regular file"),
    (lambda d: d / "missing.json", "no such task file"),
])
def test_only_regular_files_are_read(tmp_path, make, words):
    with pytest.raises(FileError, match=words):
        read_json(make(tmp_path), "task file")


def test_a_file_over_the_size_bound_is_refused(tmp_path, monkeypatch):
    import treesynth_cas.files as files
    monkeypatch.setattr(files, "MAX_INPUT_BYTES", 100)
    with pytest.raises(FileError, match="more than"):
        read_json(_file(tmp_path, '{"a": "' + "x" * 200 + '"}'))


def test_write_goes_through_a_link_and_keeps_it(tmp_path):
    real = tmp_path / "real.json"
    real.write_text("{}")
    real.chmod(0o640)
    link = tmp_path / "link.json"
    link.symlink_to(real)
    write_json(link, {"a": 1})
    assert link.is_symlink() and json.loads(real.read_text()) == {"a": 1}
    assert stat.S_IMODE(real.stat().st_mode) == 0o640
    assert sorted(p.name for p in tmp_path.iterdir()) == ["link.json", "real.json"]


@pytest.mark.parametrize("target,words", [
    ("/dev/null", "is a character device; only a regular file is replaced"),
    ("DIR", "names a directory"),
    ("DIR/", "names a directory"),
    ("new/", "names a directory"),
    ("FILE/x", "is not a directory"),
    ("", "the output file name is empty"),
    ("/proc/version", "cannot write here"),
])
def test_targets_that_are_not_files_are_refused(tmp_path, target, words):
    (tmp_path / "file").write_text("x")
    target = target.replace("DIR", str(tmp_path)).replace("FILE", str(tmp_path / "file"))
    if target == "new/":
        target = str(tmp_path / "new") + "/"
    with pytest.raises(FileError, match=words):
        check_writable(target)
    with pytest.raises(FileError, match=words if target != "/proc/version" else "cannot write"):
        write_json(target, {"a": 1})
    assert os.path.exists("/dev/null") and stat.S_ISCHR(os.stat("/dev/null").st_mode)
    assert sorted(p.name for p in tmp_path.iterdir()) == ["file"]


def test_a_link_to_a_device_is_refused(tmp_path):
    link = tmp_path / "out.json"
    link.symlink_to("/dev/null")
    with pytest.raises(FileError, match="character device"):
        write_json(link, {})
    assert link.is_symlink()


def test_a_failed_write_leaves_the_old_file_and_no_temporary(tmp_path, monkeypatch):
    p = tmp_path / "out.json"
    p.write_text('{"old": true}')

    def full(*args):
        raise OSError(28, "No space left on device")
    monkeypatch.setattr(os, "fsync", full)
    with pytest.raises(FileError) as info:
        write_json(p, {"new": True})
    assert str(info.value) == f"{p}: cannot write: No space left on device"
    assert json.loads(p.read_text()) == {"old": True}
    assert [q.name for q in tmp_path.iterdir()] == ["out.json"]


def test_missing_folders_are_made(tmp_path):
    write_json(tmp_path / "a" / "b" / "c.json", [1.5, float("nan")])
    assert json.loads((tmp_path / "a" / "b" / "c.json").read_text()) == [1.5, None]


@pytest.mark.skipif(os.geteuid() == 0, reason="root writes into read-only folders")
def test_a_read_only_folder_is_found_before_the_run(tmp_path):
    d = tmp_path / "ro"
    d.mkdir()
    d.chmod(0o500)
    try:
        with pytest.raises(FileError, match="cannot write here"):
            check_writable(d / "x.json")
    finally:
        d.chmod(0o700)
