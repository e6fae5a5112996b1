"""barleydem.store: finished runs packed on one machine and resumed from on another."""
from __future__ import annotations

import io
import json
import os
import tarfile
from pathlib import Path

import pytest
from click.testing import CliRunner

from fake_engine import invocations
from barleydem import scenario
from barleydem.cli import main
from barleydem.runner import execute
from barleydem.store import StoreError, pack, unpack

FAKE = Path(__file__).parent / "data" / "scenarios" / "fake-plane.toml"


def _runs(root: Path, seeds=(1, 2, 3)):
    sc = scenario.load(str(FAKE))
    return sc, [execute(sc, s, root) for s in seeds]


def test_a_store_packed_and_unpacked_elsewhere_runs_nothing_again(counter, tmp_path):
    sc, first = _runs(tmp_path / "a")
    failing = sc.with_params({"fail_rate": 1.0})
    with pytest.raises(Exception):
        execute(failing, 9, tmp_path / "a")
    n_before = len(invocations(counter))
    s = pack(tmp_path / "a", tmp_path / "runs.tar.gz")
    assert (s.runs, s.failed) == (4, 1)
    u = unpack(tmp_path / "runs.tar.gz", tmp_path / "b")
    assert (u.runs, u.failed, u.skipped) == (4, 1, [])
    again = [execute(sc, s, tmp_path / "b") for s in (1, 2, 3)]
    assert len(invocations(counter)) == n_before          # no engine run: every result read back
    assert all(r["cached"] for r in again)
    assert [r["y"] for r in again] == [r["y"] for r in first]
    assert all(Path(r["run_dir"]).parent == (tmp_path / "b").resolve() for r in again)
    # the failed run came along as data (FAILED.json), not as a result
    failed = [d for d in (tmp_path / "b").iterdir() if (d / "FAILED.json").is_file()]
    assert len(failed) == 1 and not (failed[0] / "result.json").exists()
    # unpacking again keeps what is there
    assert unpack(tmp_path / "runs.tar.gz", tmp_path / "b").skipped == sorted(d.name for d in (tmp_path / "a").iterdir()
                                                                                if d.is_dir())


def test_unpacked_runs_keep_the_times_they_were_written(counter, tmp_path):
    """A campaign's active wall time is read from spec.json and result.json times: an unpacked
    store must keep the machine's times, not the unpacking's (a campaign resumed elsewhere would
    count its earlier sessions as zero)."""
    _runs(tmp_path / "a")
    for i, d in enumerate(sorted(p for p in (tmp_path / "a").iterdir() if p.is_dir())):
        os.utime(d / "spec.json", (1_700_000_000 + 100 * i,) * 2)
        os.utime(d / "result.json", (1_700_000_060 + 100 * i,) * 2)
    pack(tmp_path / "a", tmp_path / "runs.tar.gz")
    unpack(tmp_path / "runs.tar.gz", tmp_path / "b")
    for d in (p for p in (tmp_path / "a").iterdir() if p.is_dir()):
        for f in ("spec.json", "result.json"):
            assert (tmp_path / "b" / d.name / f).stat().st_mtime == (d / f).stat().st_mtime, (d.name, f)


def test_an_unfinished_run_is_left_out_and_an_unfinished_folder_is_replaced(counter, tmp_path):
    _runs(tmp_path / "a", seeds=(1,))
    (tmp_path / "a" / "fake-0123456789abcdef").mkdir()           # a run that never finished
    (tmp_path / "a" / "fake-0123456789abcdef" / "spec.json").write_text("{}")
    assert pack(tmp_path / "a", tmp_path / "p.tar.gz").runs == 1
    done = next(d for d in (tmp_path / "a").iterdir() if (d / "result.json").is_file())
    half = tmp_path / "b" / done.name
    half.mkdir(parents=True)
    (half / "spec.json").write_text("{}")                        # the same run, interrupted here
    assert unpack(tmp_path / "p.tar.gz", tmp_path / "b").runs == 1
    assert (half / "result.json").is_file()
    assert not [p for p in (tmp_path / "b").iterdir() if p.name.startswith(".unpack-")]


def _linked_store(store: Path, test: str, outputs=()) -> tuple[Path, Path]:
    """A prepared run (its restart) and a run that links to it, both finished, with ``outputs``."""
    pre, dep = store / f"{test}-00000000000000aa", store / f"{test}-00000000000000bb"
    for d in (pre, dep):
        d.mkdir(parents=True)
        (d / "spec.json").write_text("{}")
        (d / "result.json").write_text(json.dumps({"run_dir": str(d)}))
        for name in outputs:
            (d / name).write_bytes(b"output")
    (pre / "packed.restart").write_bytes(b"\x00restart")
    (dep / "packed.restart").symlink_to(Path("..") / pre.name / "packed.restart")
    return pre, dep


def test_files_that_other_runs_link_to_are_packed(tmp_path):
    store = tmp_path / "a"
    pre, dep = _linked_store(store, "prep")
    (pre / "log.engine").write_text("a log stays behind")
    s = pack(store, tmp_path / "p.tar.gz")
    assert (s.runs, s.linked_files) == (2, 1)
    with tarfile.open(tmp_path / "p.tar.gz") as tar:
        names = sorted(tar.getnames())
    assert names == sorted([f"{dep.name}/result.json", f"{dep.name}/spec.json", f"{pre.name}/packed.restart",
                            f"{pre.name}/result.json", f"{pre.name}/spec.json"])
    unpack(tmp_path / "p.tar.gz", tmp_path / "b")
    assert (tmp_path / "b" / pre.name / "packed.restart").read_bytes() == b"\x00restart"
    assert json.loads((tmp_path / "b" / dep.name / "result.json").read_text())["run_dir"] == \
        str((tmp_path / "b" / dep.name).resolve())


def test_records_only_leaves_the_report_outputs_behind_but_keeps_linked_files(tmp_path):
    store = tmp_path / "a"
    pre, dep = _linked_store(store, "repose", outputs=("heap_side.png",))
    full = pack(store, tmp_path / "full.tar.gz")
    lean = CliRunner().invoke(main, ["store", "pack", str(store), "--out", str(tmp_path / "lean.tar.gz"),
                                     "--records-only"])
    assert lean.exit_code == 0, lean.output
    with tarfile.open(tmp_path / "full.tar.gz") as tar:
        assert sum(n.endswith("heap_side.png") for n in tar.getnames()) == 2
    with tarfile.open(tmp_path / "lean.tar.gz") as tar:
        names = sorted(tar.getnames())
    assert names == [f"{pre.name}/packed.restart", f"{pre.name}/result.json", f"{pre.name}/spec.json",
                     f"{dep.name}/result.json", f"{dep.name}/spec.json"]
    assert full.runs == 2 and "packed 2 run folders" in lean.output
    u = unpack(tmp_path / "lean.tar.gz", tmp_path / "b")
    assert u.runs == 2 and (tmp_path / "b" / pre.name / "packed.restart").read_bytes() == b"\x00restart"


def test_a_packing_restart_survives_a_second_pack_of_an_unpacked_store(tmp_path):
    """An unpacked store has no links (they are not packed): the packing's restart must be packed
    again all the same, or the third machine's new design points would find no packing to start from."""
    store = tmp_path / "a"
    pre, dep = _linked_store(store, "repose-packing")
    pack(store, tmp_path / "one.tar.gz", records_only=True)
    unpack(tmp_path / "one.tar.gz", tmp_path / "b")
    assert not any(p.is_symlink() for p in (tmp_path / "b").rglob("*"))
    again = pack(tmp_path / "b", tmp_path / "two.tar.gz", records_only=True)
    assert again.linked_files == 1
    with tarfile.open(tmp_path / "two.tar.gz") as tar:
        assert f"{pre.name}/packed.restart" in tar.getnames()
    unpack(tmp_path / "two.tar.gz", tmp_path / "c")
    assert (tmp_path / "c" / pre.name / "packed.restart").read_bytes() == b"\x00restart"


def test_records_only_keeps_the_bend_load_curve_the_diagnosis_reads(tmp_path):
    store = tmp_path / "a"
    pre, dep = _linked_store(store, "bend", outputs=("load_curve.csv",))
    pack(store, tmp_path / "lean.tar.gz", records_only=True)
    with tarfile.open(tmp_path / "lean.tar.gz") as tar:
        assert sum(n.endswith("/load_curve.csv") for n in tar.getnames()) == 2
    u = unpack(tmp_path / "lean.tar.gz", tmp_path / "b")
    assert u.runs == 2 and u.linked_files == 1
    assert (tmp_path / "b" / dep.name / "load_curve.csv").read_bytes() == b"output"


def _archive(path: Path, members: list[tuple[str, bytes | None]]) -> Path:
    with tarfile.open(path, "w:gz") as tar:
        for name, data in members:
            info = tarfile.TarInfo(name)
            if data is None:
                info.type, info.linkname = tarfile.SYMTYPE, "/etc/passwd"
                tar.addfile(info)
            else:
                info.size = len(data)
                tar.addfile(info, io.BytesIO(data))
    return path


@pytest.mark.parametrize("members, why", [
    ([("../evil-0123456789abcdef/spec.json", b"{}")], "member '../evil"),
    ([("/abs-0123456789abcdef/spec.json", b"{}")], "not a run folder's regular file"),
    ([("bend-0123456789abcdef/spec.json", b"{}"), ("bend-0123456789abcdef/result.json", None)],
     "not a run folder's regular file"),
    ([("bend-0123456789abcdef/result.json", b"{}")], "has no spec.json"),
    ([("bend-0123456789abcdef/spec.json", b"{}"), ("bend-0123456789abcdef/result.json", b"[1]")],
     "not a JSON object"),
])
def test_a_bad_archive_is_refused_with_its_name_and_nothing_half_written(tmp_path, members, why):
    arc = _archive(tmp_path / "bad.tar.gz", members)
    with pytest.raises(StoreError, match=why) as exc:
        unpack(arc, tmp_path / "b")
    assert str(arc) in str(exc.value)
    assert not (tmp_path / "b").exists() or not any((tmp_path / "b").iterdir())
    assert not (tmp_path / "etc").exists()


def test_the_cli_packs_unpacks_and_exits_2_on_a_bad_archive(counter, tmp_path):
    _runs(tmp_path / "a", seeds=(1, 2))
    cli = CliRunner()
    r = cli.invoke(main, ["store", "pack", str(tmp_path / "a"), "--out", str(tmp_path / "p.tar.gz")])
    assert r.exit_code == 0 and "packed 2 run folders" in r.output
    r = cli.invoke(main, ["store", "unpack", str(tmp_path / "p.tar.gz"), str(tmp_path / "b")])
    assert r.exit_code == 0 and "unpacked 2 run folders" in r.output
    (tmp_path / "junk.tar.gz").write_text("not an archive")
    r = cli.invoke(main, ["store", "unpack", str(tmp_path / "junk.tar.gz"), str(tmp_path / "c")])
    assert r.exit_code == 2 and "junk.tar.gz: not a .tar.gz archive" in r.output
    r = cli.invoke(main, ["store", "pack", str(tmp_path / "none"), "--out", str(tmp_path / "x.tar.gz")])
    assert r.exit_code == 2 and "no such run store" in r.output and not (tmp_path / "x.tar.gz").exists()


@pytest.mark.engine
def test_a_real_repose_run_and_its_packing_resume_on_another_store(tiny_repose_run, tmp_path):
    """LIGGGHTS: the point is read back, and its packing's restart arrives for new points of that seed."""
    sc, root, first = tiny_repose_run
    s = pack(root, tmp_path / "p.tar.gz")
    assert s.runs >= 2 and s.linked_files >= 1
    unpack(tmp_path / "p.tar.gz", tmp_path / "b")
    again = execute(sc, 3, tmp_path / "b")
    assert again["cached"] and again["angle_image_deg"] == first["angle_image_deg"]
    packing = first["requires"]["repose-packing"]["run_id"]
    restart = tmp_path / "b" / f"repose-packing-{packing}" / "packed.restart"
    assert restart.is_file() and restart.stat().st_size == (root / restart.parent.name / "packed.restart").stat().st_size


def test_a_packing_without_its_restart_is_prepared_again_for_a_new_point(tiny_repose_run, tmp_path):
    """LIGGGHTS: a store whose packing folder lost its restart (packed again, before the fix, from an
    unpacked store) still serves a new design point of that seed: the packing is run again, not linked
    to a missing file."""
    sc, root, first = tiny_repose_run
    pack(root, tmp_path / "p.tar.gz")
    unpack(tmp_path / "p.tar.gz", tmp_path / "b")
    packing = tmp_path / "b" / f"repose-packing-{first['requires']['repose-packing']['run_id']}"
    (packing / "packed.restart").unlink()
    other = sc.with_params({"lift_speed_m_s": sc.params.lift_speed_m_s * 1.5})   # the same packing
    res = execute(other, 3, tmp_path / "b")
    assert not res["cached"] and res["requires"]["repose-packing"]["run_id"] == first["requires"]["repose-packing"]["run_id"]
    assert (packing / "packed.restart").is_file()
