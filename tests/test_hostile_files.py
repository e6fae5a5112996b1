"""Hostile data files and archives: physical data reaching outside its folder, damaged archives,
and generated inputs (hypothesis) that must end in a result or a clear error, never another
exception."""
from __future__ import annotations

import dataclasses
import errno
import io
import json
import os
import shutil
import tarfile
from pathlib import Path

import numpy as np
import pandas as pd
import pytest
from click.testing import CliRunner
from hypothesis import HealthCheck, given, settings, strategies as st

import goldens
from barleydem.cli import main
from barleydem.diagnosis import physical
from barleydem.store import LIMITS, StoreError, pack, unpack

HEAD = "test,span_mm,indenter_speed_m_s,observable,replicate,value,unit,kind\n"
CURVE_ROW = "bend,40,,load_displacement,s1,{},,curve\n"


def _curve(path: Path) -> Path:
    x = np.linspace(0.0, 3.0, 301)
    pd.DataFrame({"disp_mm": x, "load_N": np.where(x < 2.0, 1.5 * x - 0.1 * x ** 2, 0.2)}).to_csv(path, index=False)
    return path


@pytest.mark.parametrize("where, words", [
    ("/dev/zero", "outside the data file's folder"),
    ("../../../../../../etc/passwd", "outside the data file's folder"),
    ("../outside.csv", "outside the data file's folder"),
    ("link.csv", "outside the data file's folder"),          # a link inside that points outside
    ("fifo.csv", "not a regular file"),
    ("big.csv", "more than the"),
])
def test_a_curve_path_is_confined_to_the_data_files_folder(tmp_path, where, words):
    data = tmp_path / "data"
    data.mkdir()
    _curve(tmp_path / "outside.csv")
    (data / "link.csv").symlink_to(tmp_path / "outside.csv")
    os.mkfifo(data / "fifo.csv")                              # reading it would block for ever
    _curve(data / "big.csv")
    (data / "d.csv").write_text(HEAD + CURVE_ROW.format(where))
    with pytest.raises(physical.PhysicalDataError, match=words) as exc:
        physical.read(data / "d.csv", max_file_bytes=1000)
    assert "d.csv" in str(exc.value)


def test_a_curve_inside_the_folder_is_still_read(tmp_path):
    (tmp_path / "curves").mkdir()
    _curve(tmp_path / "curves" / "c1.csv")
    (tmp_path / "d.csv").write_text(HEAD + CURVE_ROW.format("curves/c1.csv"))
    assert physical.read(tmp_path / "d.csv").observations


CELLS = st.one_of(st.sampled_from(["bend", "repose", "40", "", "peak_load_N", "angle_image_deg", "N", "curve",
                                   "mean", "sd", "n", "cv_percent", "nan", "1e400", "-3", "2.5", "c.csv",
                                   "../c.csv", "/dev/zero", "\x00", "\"", "é"]),
                  st.text(max_size=6))


@settings(max_examples=60, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(header=st.lists(st.sampled_from(["test", "span_mm", "indenter_speed_m_s", "lift_speed_m_s", "observable",
                                        "replicate", "value", "unit", "kind", "x"]), min_size=1, max_size=9),
       rows=st.lists(st.lists(CELLS, min_size=0, max_size=9), max_size=6),
       raw=st.binary(max_size=40))
def test_generated_physical_files_give_data_or_a_physical_data_error(tmp_path, header, rows, raw):
    if not (tmp_path / "c.csv").is_file():
        _curve(tmp_path / "c.csv")
    text = ",".join(header) + "\n" + "".join(",".join(r) + "\n" for r in rows)
    path = tmp_path / "g.csv"
    path.write_bytes(text.encode("utf-8", "surrogatepass") + raw)
    try:
        physical.read(path)
    except physical.PhysicalDataError as exc:
        assert str(path) in str(exc) or "c.csv" in str(exc)


def _tar(members: list[tuple[str, bytes]]) -> bytes:
    buf = io.BytesIO()
    with tarfile.open(fileobj=buf, mode="w:gz") as tar:
        for name, data in members:
            info = tarfile.TarInfo(name)
            info.size = len(data)
            tar.addfile(info, io.BytesIO(data))
    return buf.getvalue()


def _good(n: int = 3) -> bytes:
    out = []
    for i in range(n):
        name = f"fake-{i:016x}"
        out += [(f"{name}/spec.json", b"{}"), (f"{name}/result.json", json.dumps({"run_dir": "x", "y": i}).encode())]
    return _tar(out)


@pytest.mark.parametrize("spoil, words", [
    (lambda b: b[: len(b) // 2], "damaged"),
    (lambda b: b[:30] + bytes([b[30] ^ 0xFF]) + b[31:], "damaged"),
    (lambda b: b"", "damaged"),
])
def test_a_truncated_or_corrupt_archive_is_a_clear_error(tmp_path, spoil, words):
    (tmp_path / "a.tar.gz").write_bytes(spoil(_good()))
    r = CliRunner().invoke(main, ["store", "unpack", str(tmp_path / "a.tar.gz"), str(tmp_path / "s")])
    assert r.exit_code == 2 and words in r.output and "a.tar.gz" in r.output, r.output
    assert "Aborted" not in r.output and isinstance(r.exception, SystemExit)
    assert not (tmp_path / "s").exists() or not any((tmp_path / "s").iterdir())


def test_a_member_larger_than_its_limit_is_refused_before_anything_is_written(tmp_path):
    big = _tar([("fake-00000000000000aa/spec.json", b"{}"), ("fake-00000000000000aa/result.json", b"{}"),
                ("fake-00000000000000aa/packed.restart", bytes(1_000_000))])   # 1 MB of zeros: ~1 kB packed
    (tmp_path / "a.tar.gz").write_bytes(big)
    with pytest.raises(StoreError, match="more than the 10000"):
        unpack(tmp_path / "a.tar.gz", tmp_path / "s", limits=dataclasses.replace(LIMITS, linked_bytes=10_000))
    assert not (tmp_path / "s").exists() or not any((tmp_path / "s").iterdir())


def test_a_symlinked_run_folder_in_the_store_is_refused(tmp_path):
    (tmp_path / "a.tar.gz").write_bytes(_good(1))
    (tmp_path / "s").mkdir()
    (tmp_path / "precious").mkdir()
    (tmp_path / "precious" / "keep").write_text("keep")
    (tmp_path / "s" / "fake-0000000000000000").symlink_to(tmp_path / "precious")
    r = CliRunner().invoke(main, ["store", "unpack", str(tmp_path / "a.tar.gz"), str(tmp_path / "s")])
    assert r.exit_code == 2 and "is a link, not a run folder" in r.output, r.output
    assert (tmp_path / "precious" / "keep").read_text() == "keep"


def test_file_errors_of_pack_and_unpack_are_clear(tmp_path):
    (tmp_path / "a.tar.gz").write_bytes(_good(1))
    (tmp_path / "file").write_text("x")
    cli = CliRunner()
    r = cli.invoke(main, ["store", "unpack", str(tmp_path / "a.tar.gz"), str(tmp_path / "file")])
    assert r.exit_code == 2 and "is a file, not a run store" in r.output, r.output
    unpack(tmp_path / "a.tar.gz", tmp_path / "s")
    (tmp_path / "ro").mkdir()
    os.chmod(tmp_path / "ro", 0o500)
    try:
        r = cli.invoke(main, ["store", "pack", str(tmp_path / "s"), "--out", str(tmp_path / "ro" / "p.tar.gz")])
    finally:
        os.chmod(tmp_path / "ro", 0o700)
    if os.geteuid() != 0:   # root writes anywhere
        assert r.exit_code == 2 and "cannot write the archive" in r.output, r.output
    r = cli.invoke(main, ["store", "pack", str(tmp_path / "s"), "--out", str(tmp_path / "file" / "p.tar.gz")])
    assert r.exit_code == 2 and "cannot write the archive" in r.output and r.exception is not None \
        and isinstance(r.exception, SystemExit), r.output


def test_a_full_disk_while_unpacking_is_a_clear_error(tmp_path, monkeypatch):
    (tmp_path / "a.tar.gz").write_bytes(_good(3))

    def full(*a, **k):
        raise OSError(28, "No space left on device")

    monkeypatch.setattr("barleydem.store.shutil.copyfileobj", full)
    r = CliRunner().invoke(main, ["store", "unpack", str(tmp_path / "a.tar.gz"), str(tmp_path / "s")])
    assert r.exit_code == 2 and "No space left on device" in r.output, r.output
    assert not any((tmp_path / "s").iterdir())


def test_files_written_through_temporary_files_follow_the_umask(tmp_path):
    (tmp_path / "a.tar.gz").write_bytes(_good(1))
    old = os.umask(0o002)
    try:
        unpack(tmp_path / "a.tar.gz", tmp_path / "s")
        pack(tmp_path / "s", tmp_path / "p.tar.gz")
    finally:
        os.umask(old)
    run = tmp_path / "s" / "fake-0000000000000000"
    assert (run.stat().st_mode & 0o777) == 0o775
    assert ((run / "result.json").stat().st_mode & 0o777) == 0o664
    assert ((tmp_path / "p.tar.gz").stat().st_mode & 0o777) == 0o664


ARCHIVE_NAMES = st.one_of(st.sampled_from(["fake-0000000000000001", "bend-00000000000000ff", "../x", "/abs", "a",
                                           "fake-0000000000000001/..", ""]),
                          st.text(alphabet="abcdef0123456789-./", max_size=24))
FILE_NAMES = st.sampled_from(["spec.json", "result.json", "FAILED.json", "packed.restart", "load_curve.csv",
                              "..", "a/b", ".hidden", "x" * 120])
CONTENT = st.one_of(st.just(b"{}"), st.just(b"[]"), st.just(b'{"run_dir": "/etc"}'), st.binary(max_size=30))


@settings(max_examples=120, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(members=st.lists(st.tuples(ARCHIVE_NAMES, FILE_NAMES, CONTENT), max_size=6),
       cut=st.one_of(st.none(), st.integers(min_value=0, max_value=400)),
       kind=st.sampled_from(["file", "dir", "symlink"]))
def test_generated_archives_unpack_whole_or_give_a_store_error(tmp_path_factory, members, cut, kind):
    tmp = tmp_path_factory.mktemp("arc")
    buf = io.BytesIO()
    with tarfile.open(fileobj=buf, mode="w:gz") as tar:
        for i, (folder, fname, data) in enumerate(members):
            info = tarfile.TarInfo(f"{folder}/{fname}" if folder else fname)
            if kind == "symlink" and i == 0:
                info.type, info.linkname = tarfile.SYMTYPE, "/etc/passwd"
                tar.addfile(info)
            elif kind == "dir" and i == 0:
                info.type = tarfile.DIRTYPE
                tar.addfile(info)
            else:
                info.size = len(data)
                tar.addfile(info, io.BytesIO(data))
    raw = buf.getvalue()
    (tmp / "a.tar.gz").write_bytes(raw if cut is None else raw[:cut])
    store = tmp / "store" / "runs"
    try:
        s = unpack(tmp / "a.tar.gz", store)
    except StoreError as exc:
        assert "a.tar.gz" in str(exc) or str(store) in str(exc)
        return
    # what was unpacked is whole run folders inside the store, and nothing outside it
    for d in store.iterdir():
        assert not d.name.startswith(".unpack-")
        assert (d / "spec.json").is_file() and ((d / "result.json").is_file() or (d / "FAILED.json").is_file())
    assert sorted(p.name for p in (tmp / "store").iterdir()) == ["runs"]
    assert s.runs == len(list(store.iterdir()))


def test_a_lock_that_is_a_folder_and_a_scenario_under_a_non_utf8_name_are_handled(counter, tmp_path):
    far = goldens.fake_variant(tmp_path, "fake-far", target=500.0)
    (tmp_path / "c" / ".lock").mkdir(parents=True)
    r = CliRunner().invoke(main, ["calibrate", "rigid", "--scenario", str(far), "--campaign", str(tmp_path / "c")])
    assert r.exit_code == 2 and ".lock: cannot take the campaign lock" in r.output, r.output
    odd = Path(os.fsdecode(bytes(tmp_path / "sc") + b"\xff.toml"))
    shutil.copy(far, odd)
    r = CliRunner().invoke(main, ["calibrate", "rigid", "--scenario", str(odd), "--campaign", str(tmp_path / "d")])
    assert r.exit_code == 3 and isinstance(r.exception, SystemExit), r.output
    assert "\\udcff" in (tmp_path / "d" / "scenario.toml").read_text()


def test_a_full_disk_while_calibrating_stops_with_a_message_and_resumes_right(counter, tmp_path, monkeypatch):
    from barleydem import runner
    from barleydem.campaign import files as campaign_files

    far = goldens.fake_variant(tmp_path, "fake-far", target=500.0)
    calls = {"n": 0}
    real = campaign_files.atomic_write

    def filling(path, write):
        calls["n"] += 1
        if calls["n"] > 40:
            raise OSError(errno.ENOSPC, "No space left on device", str(path))
        real(path, write)

    monkeypatch.setattr(campaign_files, "atomic_write", filling)
    monkeypatch.setattr(runner, "atomic_write", filling)
    args = ["calibrate", "rigid", "--scenario", str(far), "--jobs", "2", "--campaign"]
    r = CliRunner().invoke(main, [*args, str(tmp_path / "c")])
    assert r.exit_code == 1 and "No space left on device" in r.output and "rerun the same command" in r.output, \
        r.output
    assert isinstance(r.exception, SystemExit) and not list((tmp_path / "c").glob("runs/*/FAILED.json"))
    monkeypatch.setattr(campaign_files, "atomic_write", real)
    monkeypatch.setattr(runner, "atomic_write", real)
    assert CliRunner().invoke(main, [*args, str(tmp_path / "c")]).exit_code == 3
    assert CliRunner().invoke(main, [*args, str(tmp_path / "ref")]).exit_code == 3
    got, want = (pd.read_csv(tmp_path / d / "results.csv").drop(columns=["wall_s", "engine_cpu_s"])
                 for d in ("c", "ref"))
    pd.testing.assert_frame_equal(got, want)
