"""The results folder's manifest contract (docs/results.md, "The manifest"): a stage is marked started before it
writes and done after, with the sha256 of every file it wrote; the report draws only those files and refuses a
folder whose files disagree with them; ``efclab run`` refuses (or with --force replaces) another run's folder."""

from __future__ import annotations

import json

import pytest
from reports_testkit import sweep_frame

import efclab.pipeline as run_module
from efclab.cli import main
from efclab.errors import InputError
from efclab.fileio import sha256_of_file
from efclab.pipeline import RunSettings, StageSkipped, run_main_job
from efclab.reports.document import build_report


def _stages(monkeypatch, report: bool = False, **replacements):
    """Every stage skips except the replaced ones (and the real report stage when ``report``: it draws a PDF)."""

    def absent(context):
        raise StageSkipped("not in this test")

    stages = tuple(
        (name, replacements.get(name, stage if (name == "report" and report) else absent))
        for name, stage in run_module.STAGES
    )
    monkeypatch.setattr(run_module, "STAGES", stages)


def _sweep(context):
    sweep_frame(("soft", "sh", "efc")).to_csv(context.path("sweep/sweep.csv"), index=False)
    return "3 strategies"


def _manifest(directory):
    return json.loads((directory / "manifest.json").read_text(encoding="utf-8"))


def test_each_finished_stage_lists_the_files_it_wrote_with_their_hashes(tmp_path, monkeypatch):
    _stages(monkeypatch, report=True, sweep=_sweep)
    directory = tmp_path / "results"
    run_main_job(directory, RunSettings(quick=True, seed=1, progress=False))
    manifest = _manifest(directory)
    stages = {stage["name"]: stage for stage in manifest["settings"]["stages"]}
    assert stages["sweep"]["status"] == "done" and stages["sweep"]["files"] == ["sweep/sweep.csv"]
    assert stages["tune"]["status"] == "skipped" and stages["tune"]["files"] == []
    assert manifest["files"] == {"sweep/sweep.csv": sha256_of_file(directory / "sweep" / "sweep.csv")}
    assert (directory / "report.pdf").exists() and "report.pdf" not in manifest["files"]  # efclab report rewrites it


def test_an_interrupted_stage_stays_marked_and_its_files_are_not_drawn(tmp_path, monkeypatch):
    def interrupted_tune(context):
        context.path("tune/grid.csv").write_text("half a grid\n", encoding="utf-8")
        raise KeyboardInterrupt

    _stages(monkeypatch, sweep=_sweep, tune=interrupted_tune)
    directory = tmp_path / "results"
    with pytest.raises(KeyboardInterrupt):
        run_main_job(directory, RunSettings(quick=True, seed=1, progress=False))
    manifest = _manifest(directory)
    statuses = [(stage["name"], stage["status"]) for stage in manifest["settings"]["stages"]]
    assert statuses == [("identify", "skipped"), ("sweep", "done"), ("tune", "interrupted")]
    assert list(manifest["files"]) == ["sweep/sweep.csv"]
    # The half-written grid is not drawn (nor refused as corrupt): the manifest does not vouch for it.
    summary = build_report(directory, tmp_path / "report.pdf", ["all"])
    assert summary.included == ("sweep",) and "tune" in summary.absent


def test_the_report_refuses_a_file_changed_since_the_run(tmp_path, monkeypatch, capsys):
    _stages(monkeypatch, sweep=_sweep)
    directory = tmp_path / "results"
    run_main_job(directory, RunSettings(quick=True, seed=1, progress=False))
    table = directory / "sweep" / "sweep.csv"
    table.write_text(table.read_text(encoding="utf-8").replace("soft", "sh", 1), encoding="utf-8")
    report = directory / "report.pdf"
    report.write_bytes(b"the earlier report")
    before = sha256_of_file(report)
    assert main(["report", "--from", str(directory)]) == 2
    error = capsys.readouterr().err
    assert "sweep/sweep.csv: changed since the run" in error and len(error.splitlines()) == 1
    assert sha256_of_file(report) == before
    table.unlink()
    assert main(["report", "--from", str(directory)]) == 2
    assert "sweep.csv: listed in" in capsys.readouterr().err


def test_run_refuses_another_runs_folder_unless_forced_and_then_leaves_none_of_it(tmp_path, monkeypatch, capsys):
    _stages(monkeypatch, sweep=_sweep)
    directory = tmp_path / "results"
    run_main_job(directory, RunSettings(quick=True, seed=1, progress=False))
    (directory / "tune").mkdir()
    (directory / "tune" / "grid.csv").write_text("from the other run\n", encoding="utf-8")
    listing = sorted(path.relative_to(directory).as_posix() for path in directory.rglob("*"))
    assert main(["run", "--out", str(directory), "--quick", "--seed", "2", "--no-progress"]) == 2
    error = capsys.readouterr().err
    assert "holds the results of another run ('efclab run --quick' with seed 1)" in error
    assert len(error.splitlines()) == 1
    assert sorted(path.relative_to(directory).as_posix() for path in directory.rglob("*")) == listing
    assert main(["run", "--out", str(directory), "--quick", "--seed", "2", "--no-progress", "--force"]) == 0
    assert _manifest(directory)["seed"] == 2 and not (directory / "tune").exists()


def test_a_rerun_of_the_same_run_starts_from_an_empty_folder(tmp_path, monkeypatch):
    _stages(monkeypatch, sweep=_sweep)
    directory = tmp_path / "results"
    run_main_job(directory, RunSettings(quick=True, seed=1, progress=False))
    (directory / "compare").mkdir()
    (directory / "compare" / "indices.csv").write_text("stale\n", encoding="utf-8")
    run_main_job(directory, RunSettings(quick=True, seed=1, progress=False))
    assert not (directory / "compare").exists()


def test_a_partial_rerun_keeps_the_other_stages_and_their_hashes(tmp_path, monkeypatch):
    def tune(context):
        context.path("tune/efc.toml").write_text("[strategy]\n", encoding="utf-8")
        return "tuned"

    _stages(monkeypatch, sweep=_sweep, tune=tune)
    directory = tmp_path / "results"
    run_main_job(directory, RunSettings(quick=True, seed=1, progress=False))
    run_main_job(directory, RunSettings(quick=True, seed=1, progress=False, stages=("sweep",)))
    manifest = _manifest(directory)
    assert set(manifest["files"]) == {"sweep/sweep.csv", "tune/efc.toml"}
    assert [stage["name"] for stage in manifest["settings"]["stages"]] == ["tune", "sweep"]


def test_a_folder_without_a_run_manifest_is_drawn_as_it_is(tmp_path):
    # Put together by single verbs (efclab sweep --out DIR/sweep/sweep.csv): every file present is drawn.
    directory = tmp_path / "results"
    (directory / "sweep").mkdir(parents=True)
    sweep_frame(("soft", "efc")).to_csv(directory / "sweep" / "sweep.csv", index=False)
    assert build_report(directory, tmp_path / "report.pdf", ["sweep"]).included == ("sweep",)
    with pytest.raises(InputError, match="holds the results of another run"):
        run_main_job(directory, RunSettings(quick=True, progress=False))
