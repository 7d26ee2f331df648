"""The commit protocol: one writer at a time, healing what a killed run left, old-or-new replaces, provenance."""

from __future__ import annotations

import json
import os
import shutil
import signal
import socket
import subprocess
import sys
import time
from pathlib import Path

import pyarrow.parquet as pq
import pytest

from cli.main import main
from huron_data import Dataset
from huron_data.convert import convert
from huron_data.errors import DatasetBusyError
from huron_data.exports.gnm import GnmExportOptions, run_export_gnm
from huron_data.format import io
from huron_data.format.manifest import WRITER_LOCK_FILE, WriterRecord, check_writer, heal_dataset, writer_lock
from huron_data.format.validate import validate_dataset
from huron_data.stage import guarded_work
from tests.bagfactory import BagSpec, write_ros1_bag

T0 = 1_700_000_000_000_000_000


def bags(tmp_path: Path, names: list[str], **spec) -> list[Path]:
    return [
        write_ros1_bag(tmp_path / f"{n}.bag", BagSpec(start_ns=T0 + i * 10**12, **spec)) for i, n in enumerate(names)
    ]


def run_cli(args, capsys):
    with pytest.raises(SystemExit) as exc:
        main([str(a) for a in args])
    out = capsys.readouterr()
    return exc.value.code, out.out, out.err


def convert_process(inputs: list[Path], out: Path, cwd: Path) -> subprocess.Popen:
    cmd = [
        sys.executable,
        "-c",
        "from cli.main import main; main()",
        "convert",
        *map(str, inputs),
        "-o",
        str(out),
        "-q",
    ]
    env = {**os.environ, "PYTHONPATH": os.pathsep.join(sys.path)}
    return subprocess.Popen(cmd, env=env, cwd=cwd, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)


def wait_for(condition, timeout: float = 60.0) -> None:
    deadline = time.time() + timeout
    while not condition():
        assert time.time() < deadline, "timed out"
        time.sleep(0.005)


def _writing(out: Path) -> bool:
    """A writer holds the lock and has an episode in staging."""
    staging = out / ".staging"
    return WriterRecord.read(out / WRITER_LOCK_FILE) is not None and staging.is_dir() and any(staging.iterdir())


# --------------------------------------------------------------------------- two writers


def test_a_second_writer_is_refused_at_once_and_nothing_is_lost(tmp_path, capsys):
    first = bags(tmp_path, ["a0"], duration_s=3)
    big = bags(tmp_path, ["a1", "a2"], duration_s=20, cam_fps=10, image_size=(640, 320))
    other = bags(tmp_path, ["b0"], duration_s=3)
    out = tmp_path / "ds"
    assert convert(first, out, progress=False).ok
    a = convert_process(first + big, out, tmp_path)
    try:
        wait_for(lambda: _writing(out))
        os.kill(a.pid, signal.SIGSTOP)  # the first writer holds the lock, mid-episode
        record = WriterRecord.read(out / WRITER_LOCK_FILE)
        assert record is not None and record.pid == a.pid
        live = sorted(os.listdir(out / ".staging"))
        code, _, err = run_cli(["convert", *other, "-o", out, "-q"], capsys)
        assert code == 1 and "Traceback" not in err
        (line,) = [ln for ln in err.splitlines() if ln.strip()]
        assert f"pid {a.pid}" in line and socket.gethostname() in line and "convert" in line, line
        assert sorted(os.listdir(out / ".staging")) == live  # its live staging is left alone
        # readers keep working while the dataset is written
        ds = Dataset(out)
        assert ds.episode_ids == ["a0"] and ds.table("odometry", "a0").num_rows > 0
        assert len(ds.image("a0", "spherical", 0)) > 0
    finally:
        os.kill(a.pid, signal.SIGCONT)
    _, err = a.communicate(timeout=120)
    assert a.returncode == 0, err
    assert "FileNotFoundError" not in err
    assert WriterRecord.read(out / WRITER_LOCK_FILE) is None  # released and cleared
    code, outtext, err = run_cli(["convert", *other, "-o", out, "-q"], capsys)
    assert code == 0, err
    assert Dataset(out).episode_ids == ["a0", "a1", "a2", "b0"]
    assert validate_dataset(out) == []


def test_a_killed_writer_leaves_the_lock_free_and_the_next_one_cleans_its_staging(tmp_path):
    inputs = bags(tmp_path, ["k0", "k1"], duration_s=20, cam_fps=10, image_size=(640, 320))
    out = tmp_path / "ds"
    a = convert_process(inputs, out, tmp_path)
    wait_for(lambda: _writing(out))
    a.kill()
    a.wait()
    assert WriterRecord.read(out / WRITER_LOCK_FILE).pid == a.pid  # the dead writer's record is still there
    assert any((out / ".staging").iterdir())
    with writer_lock(out, "test") as record:  # flock was released by the kernel
        assert record.pid == os.getpid()
        assert not (out / ".staging").exists() or not any((out / ".staging").iterdir())
    assert convert(inputs, out, progress=False).ok
    assert Dataset(out).episode_ids == ["k0", "k1"] and validate_dataset(out) == []


def test_writer_lock_is_exclusive_between_processes_and_reentrant_within_one(tmp_path):
    root = tmp_path / "d"
    probe = (
        "import sys\n"
        "from huron_data.errors import DatasetBusyError\n"
        "from huron_data.format.manifest import writer_lock\n"
        "try:\n"
        "    with writer_lock(sys.argv[1], 'probe'):\n"
        "        print('got it')\n"
        "except DatasetBusyError as err:\n"
        "    print(err)\n"
    )
    env = {**os.environ, "PYTHONPATH": os.pathsep.join(sys.path)}
    with writer_lock(root, "outer") as outer:
        with writer_lock(root, "inner") as inner:
            assert inner == outer
        got = subprocess.run([sys.executable, "-c", probe, str(root)], env=env, cwd=tmp_path, capture_output=True)
        text = got.stdout.decode()
        assert f"being written by outer (pid {os.getpid()} on host {socket.gethostname()}" in text, text
    got = subprocess.run([sys.executable, "-c", probe, str(root)], env=env, cwd=tmp_path, capture_output=True)
    assert got.stdout.decode().strip() == "got it"


def test_work_of_a_writer_that_is_gone_is_refused(tmp_path):
    root = tmp_path / "d"
    with writer_lock(root, "first") as first:
        check_writer(root, first.token)
    with writer_lock(root, "second"):
        with pytest.raises(DatasetBusyError, match="the writer this work belongs to is gone"):
            check_writer(root, first.token)
        with pytest.raises(DatasetBusyError):
            guarded_work(first.token, _never, str(root))
        with io.commit_guard(lambda: check_writer(root, first.token)):
            with pytest.raises(DatasetBusyError):
                io.write_json_atomic(root / "x.json", {})
    assert not (root / "x.json").exists()


def _never(root: str) -> dict:
    raise AssertionError("ran")


# --------------------------------------------------------------------------- what killed runs leave


def test_leftover_temporary_files_never_make_a_rerun_refuse(tmp_path, capsys):
    (inp,) = bags(tmp_path, ["t0"], duration_s=2)
    out = tmp_path / "ds"
    out.mkdir()
    (out / ".manifest.json.k2x9.tmp").write_text('{"half": ')  # a killed first manifest write
    (out / WRITER_LOCK_FILE).write_text(json.dumps({"pid": 1, "host": "h", "stage": "convert", "started_ns": 0}))
    code, _, err = run_cli(["convert", inp, "-o", out, "-q"], capsys)
    assert code == 0, err
    assert sorted(p.name for p in out.iterdir() if p.name.endswith(".tmp")) == []
    export = tmp_path / "gnm"
    export.mkdir()
    (export / ".huron_export.json.abc.tmp").write_text("{")
    (export / ".staging").mkdir()
    (export / ".staging" / "t0_0.123.456").mkdir()
    run_export_gnm(out, GnmExportOptions(out=export, min_length=3), progress=False)
    assert not (export / ".huron_export.json.abc.tmp").exists() and not (export / ".staging").exists()
    assert json.loads((export / "huron_export.json").read_text())["status"] == "complete"


def test_heal_completes_or_undoes_every_interrupted_commit(tmp_path):
    inputs = bags(tmp_path, ["h0", "h1"], duration_s=2)
    out = tmp_path / "ds"
    assert convert(inputs, out, progress=False).ok
    eps = out / "episodes"
    # a non-atomic replace killed between its two renames: the old episode lies aside
    (out / ".staging").mkdir(exist_ok=True)
    os.rename(eps / "h0", out / ".staging" / "h0.aside.123")
    # a commit killed after the directory landed, before the manifest: h1 unlisted
    manifest = json.loads((out / "manifest.json").read_text())
    del manifest["episodes"]["h1"]
    (out / "manifest.json").write_text(json.dumps(manifest))
    # episodes.parquet behind the manifest, and a half-written table
    (out / "episodes.parquet").unlink()
    (eps / "h1" / ".frames.parquet.zz.tmp").write_bytes(b"PAR1")
    # a directory that never finished (no episode.json)
    (eps / "h2").mkdir()
    done = heal_dataset(out, interrupted=True)
    assert any("put episode h0 back" in d for d in done) and any("took in episode h1" in d for d in done)
    assert Dataset(out).episode_ids == ["h0", "h1"] and not (eps / "h2").exists()
    assert pq.read_table(out / "episodes.parquet")["episode_id"].to_pylist() == ["h0", "h1"]
    assert validate_dataset(out) == []
    report = convert(inputs, out, progress=False)
    assert [r.status for r in report.results] == ["skipped", "skipped"]


def test_install_dir_keeps_old_or_new_without_an_atomic_exchange(tmp_path, monkeypatch):
    final, staging, aside = tmp_path / "final", tmp_path / "staging", tmp_path / "aside"
    for d, text in ((final, "old"), (staging, "new")):
        d.mkdir()
        (d / "f").write_text(text)
    assert io.install_dir(staging, final, aside) == staging  # exchanged: the old one now lies at staging
    assert (final / "f").read_text() == "new" and (staging / "f").read_text() == "old"
    shutil.rmtree(staging)
    staging.mkdir()
    (staging / "f").write_text("newer")
    monkeypatch.setattr(io, "_exchange", lambda a, b: False)
    assert io.install_dir(staging, final, aside) == aside
    assert (final / "f").read_text() == "newer" and (aside / "f").read_text() == "new"


# --------------------------------------------------------------------------- provenance


def test_reconverting_with_other_options_keeps_the_sources_sha256(tmp_path):
    (inp,) = bags(tmp_path, ["p0"], duration_s=2)
    out = tmp_path / "ds"
    assert convert([inp], out, progress=False).ok
    before = Dataset(out).episode_meta("p0").sources
    assert before[0].sha256
    assert convert([inp], out, image_sizes={"spherical": (32, 16)}, progress=False).done
    after = Dataset(out).episode_meta("p0").sources
    assert [s.sha256 for s in after] == [s.sha256 for s in before]
    assert Dataset(out).manifest.episodes["p0"].sources == after
    # converted without sha256, then re-converted with it: computed
    out2 = tmp_path / "ds2"
    assert convert([inp], out2, source_sha256=False, progress=False).ok
    assert Dataset(out2).episode_meta("p0").sources[0].sha256 is None
    assert convert([inp], out2, image_sizes={"spherical": (32, 16)}, progress=False).done
    assert Dataset(out2).episode_meta("p0").sources[0].sha256 == before[0].sha256
