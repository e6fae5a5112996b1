"""scripts/carry_store.sh: a long command's run store packed when it ends and unpacked before the
next run of the same line (another session or machine)."""
from __future__ import annotations

import json
import os
import subprocess
import sys
import tarfile
from pathlib import Path

SCRIPT = Path(__file__).resolve().parents[1] / "scripts" / "carry_store.sh"
RUN = "bend-0123456789abcdef"


def _carry(pack: Path, store: Path, *cmd: str) -> subprocess.CompletedProcess:
    cli = pack.parent / "barleydem-cli"
    cli.write_text(f'#!/bin/sh\nexec "{sys.executable}" -c "from barleydem.cli import main; main()" "$@"\n')
    cli.chmod(0o755)
    return subprocess.run(["bash", str(SCRIPT), str(pack), str(store), "--", *cmd], capture_output=True,
                          text=True, env=dict(os.environ, BARLEYDEM=str(cli)), timeout=120)


def test_the_store_is_packed_at_the_end_and_unpacked_before_the_next_run(tmp_path):
    pack = tmp_path / "carried.tar.gz"
    write = ("import json, pathlib, sys; d = pathlib.Path(sys.argv[1]) / '%s'; d.mkdir(parents=True); "
             "(d / 'spec.json').write_text('{}'); (d / 'result.json').write_text(json.dumps({'y': 1.5}))" % RUN)
    first = _carry(pack, tmp_path / "a", sys.executable, "-c", write, str(tmp_path / "a"))
    assert first.returncode == 0, first.stderr
    with tarfile.open(pack) as tar:
        assert sorted(tar.getnames()) == [f"{RUN}/result.json", f"{RUN}/spec.json"]
    # the next session: a new store, the same line; the command finds the run before it starts
    check = ("import json, pathlib, sys; r = pathlib.Path(sys.argv[1]) / '%s' / 'result.json'; "
             "sys.exit(0 if json.loads(r.read_text())['y'] == 1.5 else 1)" % RUN)
    second = _carry(pack, tmp_path / "b", sys.executable, "-c", check, str(tmp_path / "b"))
    assert second.returncode == 0, second.stderr


def test_the_commands_exit_status_is_kept_and_bad_usage_exits_2(tmp_path):
    failed = _carry(tmp_path / "p.tar.gz", tmp_path / "s", sys.executable, "-c", "raise SystemExit(3)")
    assert failed.returncode == 3
    assert (tmp_path / "p.tar.gz").is_file()          # what there was is packed even when it fails
    bad = subprocess.run(["bash", str(SCRIPT), "p", "s", "ten", "--", "true"], capture_output=True, text=True)
    assert bad.returncode == 2 and "MINUTES must be a whole number" in bad.stderr
    short = subprocess.run(["bash", str(SCRIPT), "p"], capture_output=True, text=True)
    assert short.returncode == 2 and "usage" in short.stderr


MANY = Path(__file__).resolve().parents[1] / "scripts" / "carry_stores.sh"


def test_several_campaign_stores_are_packed_apart_and_each_comes_back_to_its_campaign(tmp_path):
    cli = tmp_path / "barleydem-cli"
    cli.write_text(f'#!/bin/sh\nexec "{sys.executable}" -c "from barleydem.cli import main; main()" "$@"\n')
    cli.chmod(0o755)
    env = dict(os.environ, BARLEYDEM=str(cli))
    write = ("import json, pathlib, sys\n"
             "for i, c in enumerate(['twin-1/truth', 'twin-1/cal', 'twin-2/cal']):\n"
             "    d = pathlib.Path(sys.argv[1]) / c / 'runs' / ('repose-%016x' % (i + 1)); d.mkdir(parents=True)\n"
             "    (d / 'spec.json').write_text('{}'); (d / 'result.json').write_text(json.dumps({'y': i}))\n"
             "    (d / 'dump.big').write_text('stays behind')\n")
    packs = tmp_path / "packs"
    first = subprocess.run(["bash", str(MANY), str(packs), str(tmp_path / "a"), "--", sys.executable, "-c", write,
                            str(tmp_path / "a")], capture_output=True, text=True, env=env, timeout=120)
    assert first.returncode == 0, first.stderr
    assert sorted(p.name for p in packs.iterdir()) == ["twin-1+cal.tar.gz", "twin-1+truth.tar.gz", "twin-2+cal.tar.gz"]
    with tarfile.open(packs / "twin-2+cal.tar.gz") as tar:
        assert sorted(tar.getnames()) == [f"repose-{3:016x}/result.json", f"repose-{3:016x}/spec.json"]
    # the next machine: each run is back in its own campaign's store before the command starts
    check = ("import json, pathlib, sys\n"
             "for i, c in enumerate(['twin-1/truth', 'twin-1/cal', 'twin-2/cal']):\n"
             "    r = pathlib.Path(sys.argv[1]) / c / 'runs' / ('repose-%016x' % (i + 1)) / 'result.json'\n"
             "    assert json.loads(r.read_text())['y'] == i\n")
    second = subprocess.run(["bash", str(MANY), str(packs), str(tmp_path / "b"), "--", sys.executable, "-c", check,
                             str(tmp_path / "b")], capture_output=True, text=True, env=env, timeout=120)
    assert second.returncode == 0, second.stderr
    (packs / "a;b.tar.gz").write_bytes(b"")
    bad = subprocess.run(["bash", str(MANY), str(packs), str(tmp_path / "c"), "--", "true"], capture_output=True,
                         text=True, env=env, timeout=120)
    assert bad.returncode == 2 and "not a pack name" in bad.stderr
