"""Run folders are whole or absent, locked, stamped with one run id, and export/report
refuse a folder that mixes runs (issue 24)."""

from __future__ import annotations

import json
import os
import subprocess
import sys
import textwrap

import numpy as np
import pandas as pd
import pytest
from robust_mission import FILTER, small_mission

from navfusion.errors import MissionError
from navfusion.io.output import (
    check_output_path,
    check_run_folder,
    json_safe,
    output_lock,
    sha256,
)
from navfusion.pipeline import process
from navfusion.solution import Solution, read_solution


@pytest.fixture(scope="module")
def solution():
    return process(small_mission(), filter=FILTER)


def tiny_solution(**extra) -> Solution:
    table = pd.DataFrame({"t": [0.0, 1.0], "lat": [44.0, 44.0001], "lon": [-63.5, -63.5]})
    return Solution(table, {"filter": "x", "streams": {}, **extra}, **{})


def test_every_output_is_in_the_manifest_with_the_run_id(solution, tmp_path):
    out = solution.write(tmp_path / "out")
    manifest = json.loads((out / "manifest.json").read_text())
    metrics = json.loads((out / "metrics.json").read_text())
    assert manifest["run_id"] == metrics["run_id"] == solution.metrics["run_id"]
    assert set(manifest["files"]) == {"solution.csv", "metrics.json", "innovations.csv"}
    for name, entry in manifest["files"].items():
        assert entry["sha256"] == sha256(out / name)
    assert check_run_folder(out) == metrics["run_id"]
    leftovers = [p.name for p in tmp_path.iterdir() if p.name != "out"]
    assert leftovers == []  # no temporary folder, no lock file


def test_outputs_of_an_earlier_run_are_removed_and_other_files_kept(tmp_path):
    out = tmp_path / "out"
    out.mkdir()
    (out / "currents.csv").write_text("t,method,current_n,current_e,current_d\n")
    (out / "track.geojson").write_text("{}")
    (out / "notes.txt").write_text("mine")
    tiny_solution().write(out)
    assert not (out / "currents.csv").exists() and not (out / "track.geojson").exists()
    assert (out / "notes.txt").read_text() == "mine"
    check_run_folder(out)


def test_a_failed_write_leaves_the_previous_run_whole(tmp_path, monkeypatch):
    out = tiny_solution().write(tmp_path / "out")
    before = {p.name: p.read_bytes() for p in out.iterdir()}

    def fail(*args, **kwargs):
        raise OSError(28, "No space left on device")

    monkeypatch.setattr(pd.DataFrame, "to_csv", fail)
    with pytest.raises(OSError):
        tiny_solution().write(out)
    assert {p.name: p.read_bytes() for p in out.iterdir()} == before
    assert sorted(p.name for p in tmp_path.iterdir()) == ["out"]


def test_nan_in_metrics_is_written_as_null(tmp_path):
    out = tiny_solution(accuracy={"whole_run": {"peak_pct_dt": float("nan")}}).write(tmp_path / "o")
    text = (out / "metrics.json").read_text()
    assert json.loads(text)["accuracy"]["whole_run"]["peak_pct_dt"] is None
    assert "NaN" not in text
    assert json_safe({"a": np.float64(np.inf), "b": [np.int64(3)]}) == {"a": None, "b": [3]}


def test_a_changed_or_foreign_file_makes_the_folder_refused(tmp_path):
    out = tiny_solution().write(tmp_path / "out")
    check_run_folder(out)
    (out / "innovations.csv").write_text("t,stream,nis,dof,threshold,accepted\n")
    with pytest.raises(MissionError, match="not in manifest.json"):
        read_solution(out)
    (out / "innovations.csv").unlink()
    with (out / "solution.csv").open("a") as fh:
        fh.write("2.0,44.0,-63.5\n")
    with pytest.raises(MissionError, match="changed since run"):
        read_solution(out)


def test_metrics_of_another_run_or_a_missing_manifest_is_refused(tmp_path):
    out = tiny_solution().write(tmp_path / "out")
    other = tiny_solution().write(tmp_path / "other")
    (out / "metrics.json").write_bytes((other / "metrics.json").read_bytes())
    with pytest.raises(MissionError, match="changed since run"):
        check_run_folder(out)
    (out / "manifest.json").unlink()
    with pytest.raises(MissionError, match="manifest.json: missing"):
        check_run_folder(out)


def test_a_folder_from_before_run_ids_is_still_read(tmp_path):
    out = tmp_path / "old"
    out.mkdir()
    (out / "metrics.json").write_text(json.dumps({"filter": "x"}))
    pd.DataFrame({"t": [0.0], "lat": [1.0], "lon": [2.0]}).to_csv(out / "solution.csv")
    assert check_run_folder(out) is None
    assert len(read_solution(out)) == 1


def test_the_report_refuses_a_mixed_folder(tmp_path):
    from navfusion.report.runs import load_run

    out = tiny_solution().write(tmp_path / "out")
    (out / "currents.csv").write_text("t,method,current_n,current_e,current_d\n")
    with pytest.raises(MissionError, match="mixes runs"):
        load_run(out)


def test_a_second_run_on_the_same_folder_is_refused_while_the_first_holds_it(tmp_path):
    out = tmp_path / "out"
    holder = textwrap.dedent(f"""
        import sys, time
        from navfusion.io.output import output_lock
        with output_lock({str(out)!r}):
            print("locked", flush=True)
            sys.stdin.readline()
    """)
    env = {**os.environ, "PYTHONPATH": os.pathsep.join(sys.path)}
    proc = subprocess.Popen([sys.executable, "-c", holder], stdin=subprocess.PIPE,
                            stdout=subprocess.PIPE, text=True, env=env)  # fmt: skip
    try:
        assert proc.stdout.readline().strip() == "locked"
        with pytest.raises(MissionError, match=f"another navfusion run \\(pid {proc.pid}\\)"):
            with output_lock(out):
                pass
    finally:
        proc.communicate("\n", timeout=30)
    with output_lock(out):  # released when its holder ends
        pass
    assert not (tmp_path / ".out.lock").exists()


def test_an_output_path_that_is_a_file_or_unwritable_is_refused_up_front(tmp_path):
    file = tmp_path / "taken"
    file.write_text("x")
    with pytest.raises(MissionError, match="exists and is not a folder"):
        check_output_path(file)
    with pytest.raises(MissionError, match="cannot write --out here"):
        check_output_path(file / "out")  # its parent is a file
    check_output_path(tmp_path / "new" / "out")  # creatable


@pytest.mark.skipif(os.geteuid() == 0, reason="root writes into read-only folders")
def test_a_read_only_parent_is_refused_up_front(tmp_path):
    locked = tmp_path / "ro"
    locked.mkdir()
    locked.chmod(0o500)
    try:
        with pytest.raises(MissionError, match="cannot write"):
            check_output_path(locked / "out")
    finally:
        locked.chmod(0o700)


def test_a_run_killed_while_writing_leaves_the_previous_folder_whole(tmp_path):
    import signal

    out = tiny_solution().write(tmp_path / "out")
    run_id = check_run_folder(out)
    writer = textwrap.dedent(f"""
        import time
        import pandas as pd
        from navfusion.solution import Solution

        def slow(self, path, **kwargs):
            open(path, "w").write("t,lat,lon\\n0")
            print("writing", flush=True)
            time.sleep(60)

        pd.DataFrame.to_csv = slow
        table = pd.DataFrame({{"t": [0.0], "lat": [1.0], "lon": [2.0]}})
        Solution(table, {{"filter": "y"}}).write({str(out)!r})
    """)
    env = {**os.environ, "PYTHONPATH": os.pathsep.join(sys.path)}
    proc = subprocess.Popen([sys.executable, "-c", writer], stdout=subprocess.PIPE, text=True,
                            env=env)  # fmt: skip
    assert proc.stdout.readline().strip() == "writing"
    proc.send_signal(signal.SIGKILL)
    proc.wait(timeout=30)
    assert check_run_folder(out) == run_id  # the previous run, whole
    assert list(tmp_path.glob(".out.tmp-*"))  # what the killed run left aside ...
    with output_lock(out):  # ... is removed by the next run holding the folder
        pass
    assert not list(tmp_path.glob(".out.tmp-*"))


def test_exported_tracks_carry_the_run_id(tmp_path):
    from navfusion.io.export import export_solution

    out = tiny_solution().write(tmp_path / "out")
    run_id = check_run_folder(out)
    table = read_solution(out)
    track = export_solution(table, out / "track.geojson", "geojson", run_id=run_id)
    assert json.loads(track.read_text())["navfusion_run_id"] == run_id
    kml = export_solution(table, out / "track.kml", "kml", run_id=run_id).read_text()
    assert f"<description>navfusion run {run_id}</description>" in kml
    assert check_run_folder(out) == run_id  # a derived file does not unmake the run


def test_a_folder_with_other_files_is_refused_while_half_replaced(tmp_path, monkeypatch):
    import navfusion.io.output as output

    out = tiny_solution().write(tmp_path / "out")
    (out / "notes.txt").write_text("mine")
    real_replace = os.replace
    calls = []

    def stop_after_one(src, dst):
        if calls:
            raise OSError(5, "Input/output error")
        calls.append(dst)
        real_replace(src, dst)

    monkeypatch.setattr(output.os, "replace", stop_after_one)
    with pytest.raises(OSError):
        tiny_solution().write(out)
    with pytest.raises(MissionError, match="incomplete"):
        check_run_folder(out)  # half old, half new: never taken for a run
    assert (out / "notes.txt").read_text() == "mine"
