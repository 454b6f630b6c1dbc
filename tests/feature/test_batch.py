"""End to end: `trajplan batch`: failures reported, not fatal; identical results on 1 or 2 processes; --resume;
--runs; the options shared with `solve`; and the whole thesis batch. Each test that starts worker processes is
slow; the retry of a job that lost its worker runs in this process. Signals, killed processes and unwritable
output: tests/feature/test_faults_batch.py."""

from __future__ import annotations

import csv
import json
import shutil
import time
from concurrent.futures import Executor, Future
from pathlib import Path

import h5py
import numpy as np
import pytest
from typer.testing import CliRunner

from trajplan.batch.jobs import RESULT_FILE, plan_jobs
from trajplan.batch.schedule import run_batch
from trajplan.batch.summary import write_summary
from trajplan.batch.workers import Workers, local_workers
from trajplan.cli.app import app

ROOT = Path(__file__).resolve().parents[2]
ROBOTS = ROOT / "robots"
# Seconds after which a wait for a subprocess's state fails the test: a guard against a hung command, never
# a deadline the machine must meet (each wait ends as soon as the state is reached).
GUARD = 300.0
# A solve in ~50 ms: these tests check the batch's plumbing. Without the local refinement (checked by
# tests/unit/plan/test_refine.py), which would make each solve seconds long.
TINY = "[optimizer]\npopulation = 12\ngenerations = 5\nsamples = 21\nrefine = false\n"

IBM_TASK = f"""
name = "ibm"
robot = "{ROBOTS / "ibm7535.urdf"}"

[motion]
start = [0.0, 0.689]
goal = [0.433, -0.689]

[payload]
mass = 6.0
inertia = [0.01, 0.01, 0.01, 0.0, 0.0, 0.0]

[objective]
alpha = 0.5

{TINY}seed = 11

[reference]
source = "Bendali 2012, figure 4.6"
T = 0.550
J = 0.366
"""

PLANAR_TASK = f"""
name = "planar"
robot = "{ROBOTS / "planar3r.urdf"}"

[motion]
start = [0.0, "-pi/3", "-pi/10"]
goal = ["pi", 0.0, 0.0]

{TINY}seed = 4
"""

BAD_TASK = IBM_TASK.replace("alpha = 0.5", "alpha = 1.5")  # outside [0, 1]

# Gravity alone exceeds joint 2's effort (tests/feature/test_cli.py). The worker loads puma560.urdf, which warns
# that link 3's inertia is not realisable; the batch reports that warning rather than raising it here.
INFEASIBLE_TASK = f"""
robot = "{ROBOTS / "puma560.urdf"}"

[motion]
start = [0.0, "-pi/6", 0.0, "-pi/3", 0.0, 0.0]
goal = ["2*pi/3", "pi/6", "pi/4", "pi/3", "-pi/4", "pi/6"]

[limits]
effort = [97.6, 5.0, 89.4, 24.2, 20.1, 21.3]

{TINY}"""

runner = CliRunner()


def _tasks(folder: Path, tasks: dict[str, str]) -> Path:
    for name, text in tasks.items():
        path = folder / f"{name}.toml"
        path.parent.mkdir(parents=True, exist_ok=True)
        path.write_text(text)
    return folder


def _summary(output: Path) -> dict[str, dict[str, str]]:
    with (output / "summary.csv").open() as f:
        return {row["task"]: row for row in csv.DictReader(f)}


def _datasets(path: Path) -> dict[str, np.ndarray]:
    """Every dataset of an HDF5 file (attributes hold wall times, which differ run to run)."""
    found: dict[str, np.ndarray] = {}
    with h5py.File(path) as f:
        f.visititems(lambda name, item: found.setdefault(name, item[()]) if isinstance(item, h5py.Dataset) else None)
    return found


def _assert_same_results(a: Path, b: Path, keys: list[str]) -> None:
    for key in keys:
        first, second = _datasets(a / key / "trajectory.h5"), _datasets(b / key / "trajectory.h5")
        assert first.keys() == second.keys()
        for name in first:  # bit for bit: the same seed must give the same numbers whatever ran it
            np.testing.assert_array_equal(first[name], second[name], err_msg=f"{key}: {name}")


def _verify(result: Path) -> None:
    outcome = runner.invoke(app, ["verify", str(result)])
    assert outcome.exit_code == 0, outcome.output


def _no_partial(output: Path) -> None:
    leftovers = [p for p in output.rglob("*") if p.name.endswith((".partial", ".old"))]
    assert not leftovers, leftovers


@pytest.fixture(scope="module")
def mixed(tmp_path_factory: pytest.TempPathFactory) -> tuple[Path, Path, object]:
    """Two valid tasks (one in a sub-folder), one bad, one infeasible, solved on 2 processes."""
    tmp = tmp_path_factory.mktemp("mixed")
    folder = _tasks(
        tmp / "tasks", {"a-ibm": IBM_TASK, "sub/planar": PLANAR_TASK, "bad": BAD_TASK, "infeasible": INFEASIBLE_TASK}
    )
    output = tmp / "out"
    result = runner.invoke(app, ["batch", str(folder), "-o", str(output), "-j", "2"])
    return folder, output, result


@pytest.mark.slow  # the module's batch: 2 worker processes, plots (~4 s)
def test_failures_are_reported_and_do_not_stop_the_others(mixed: tuple[Path, Path, object]) -> None:
    folder, output, result = mixed
    assert result.exit_code == 1, result.output  # 1: at least one input error (3 only when all failures infeasible)
    assert f"{folder / 'bad.toml'}: objective.alpha" in result.output
    assert "gravity torque of joint 'j2' exceeds its effort limit" in result.output
    assert "warning: infeasible: " in result.output and "link3" in result.output  # the worker's InertiaWarning
    rows = _summary(output)
    assert sorted(rows) == ["a-ibm", "bad", "infeasible", "sub/planar"]
    assert rows["a-ibm"]["status"] == rows["sub/planar"]["status"] == "ok"
    assert rows["bad"]["status"].startswith("error: ") and "objective.alpha" in rows["bad"]["status"]
    assert rows["infeasible"]["status"].startswith("infeasible: ")
    assert "| bad |" in (output / "summary.md").read_text()
    # The terminal gets the compact table (task, T, J, ratio, status) within 100 columns, then the counts.
    table = result.stdout.splitlines()[:-1]
    assert table[0].split() == ["task", "T", "[s]", "J", "J/J_ref", "status"] and len(table) == 5
    assert all(len(line) <= 100 for line in table), table
    assert result.stdout.splitlines()[-1].startswith("4 solves (0 reused, 0 retried), 2 failed, 0 not run; ")
    # two result folders, none for the failures, nothing half-written
    assert sorted(p.parent.relative_to(output).as_posix() for p in output.rglob(RESULT_FILE)) == ["a-ibm", "sub/planar"]
    assert not (output / "bad").exists() and not (output / "infeasible").exists()
    _no_partial(output)
    for key in ("a-ibm", "sub/planar"):
        _verify(output / key / "trajectory.h5")
        assert (output / key / "q.png").read_bytes()[:4] == b"\x89PNG"


@pytest.mark.slow  # the module's batch: 2 worker processes, plots
def test_summary_row_matches_the_result(mixed: tuple[Path, Path, object]) -> None:
    _, output, _ = mixed
    row = _summary(output)["a-ibm"]
    with h5py.File(output / "a-ibm" / "trajectory.h5") as f:
        T, J = f["solution"].attrs["T"], f["solution"].attrs["J"]
        evaluations = f["optimizer"].attrs["evaluations"]
    # the CSV holds repr-precision floats: the stored values read back exactly
    assert float(row["T"]) == T and float(row["J"]) == J
    assert float(row["J_best"]) == float(row["J_median"]) == float(row["J_worst"]) == J
    assert int(row["evaluations"]) == evaluations
    assert (row["robot"], row["joints"], row["alpha"], row["beta"], row["knots"]) == (
        "ibm7535.urdf",
        "2",
        "0.5",
        "1.0",
        "5/5",
    )
    assert (row["population"], row["generations"], row["runs"]) == ("12", "5", "1")
    assert row["reference"] == "Bendali 2012, figure 4.6"
    assert float(row["T_ref"]) == 0.550 and float(row["J_ref"]) == 0.366
    assert float(row["J_ratio"]) == J / 0.366


@pytest.mark.slow  # the module's batch, and one more: worker processes
def test_one_and_two_processes_give_identical_results(mixed: tuple[Path, Path, object], tmp_path: Path) -> None:
    folder, output_2, _ = mixed
    output_1 = tmp_path / "out1"
    result = runner.invoke(app, ["batch", str(folder), "-o", str(output_1), "-j", "1", "--no-plots", "-q"])
    assert result.exit_code == 1, result.output
    _assert_same_results(output_1, output_2, ["a-ibm", "sub/planar"])
    assert not list((output_1 / "a-ibm").glob("*.png"))  # --no-plots


@pytest.mark.slow  # two batches: worker processes (~1 s)
def test_resume_solves_only_what_is_missing_or_changed(tmp_path: Path) -> None:
    folder = _tasks(
        tmp_path / "tasks", {"a": IBM_TASK, "b": PLANAR_TASK, "c": IBM_TASK.replace("seed = 11", "seed = 12")}
    )
    output = tmp_path / "out"
    args = ["batch", str(folder), "-o", str(output), "-j", "2", "--no-plots", "-q"]
    assert runner.invoke(app, args).exit_code == 0
    before = {key: (output / key / RESULT_FILE).stat().st_mtime_ns for key in "abc"}
    solved_c = _datasets(output / "c" / "trajectory.h5")
    shutil.rmtree(output / "c")  # as if the batch had been stopped before c
    (output / ".c.123-dead.partial").mkdir()  # and a killed worker had left its scratch folder
    (folder / "b.toml").write_text(PLANAR_TASK + "# edited\n")  # a changed task is solved again
    time.sleep(0.01)  # mtimes have ns resolution on the test filesystems, but be safe on coarse ones
    result = runner.invoke(app, [*args[:-1], "--resume"])
    assert result.exit_code == 0, result.output
    assert "3 solves (1 reused, 0 retried), 0 failed" in result.output
    assert (output / "a" / RESULT_FILE).stat().st_mtime_ns == before["a"]
    assert (output / "b" / RESULT_FILE).stat().st_mtime_ns != before["b"]
    assert json.loads((output / "b" / RESULT_FILE).read_text())["fingerprint"] != ""
    _assert_same_results(output, output, ["c"])
    for name, value in _datasets(output / "c" / "trajectory.h5").items():
        np.testing.assert_array_equal(value, solved_c[name])  # the same task and seed: the same numbers again
    _no_partial(output)
    assert sorted(_summary(output)) == ["a", "b", "c"]


@pytest.mark.slow  # a batch: worker processes
def test_runs_report_best_median_worst(tmp_path: Path) -> None:
    folder = _tasks(tmp_path / "tasks", {"planar": PLANAR_TASK})
    output = tmp_path / "out"
    result = runner.invoke(app, ["batch", str(folder), "-o", str(output), "--runs", "3", "--seed", "5", "--no-plots"])
    assert result.exit_code == 0, result.output
    runs = sorted((output / "planar").iterdir())
    assert [p.name for p in runs] == ["run-000", "run-001", "run-002"]
    stored = [json.loads((p / RESULT_FILE).read_text()) for p in runs]
    assert [s["seed"] for s in stored] == [5, 6, 7]
    values = sorted(s["J"] for s in stored)
    assert len(set(values)) == 3, values  # different seeds, different optima at 5 generations
    row = _summary(output)["planar"]
    assert row["runs"] == "3"
    assert [float(row[c]) for c in ("J_best", "J_median", "J_worst")] == values
    assert float(row["J"]) == values[0]
    assert float(row["J_spread_pct"]) == pytest.approx(100 * (values[1] - values[0]) / values[0], rel=1e-12)


@pytest.mark.slow  # a batch: worker processes
def test_options_are_checked_as_on_solve(tmp_path: Path) -> None:
    folder = _tasks(tmp_path / "tasks", {"a": IBM_TASK})
    task = folder / "a.toml"
    solve = runner.invoke(app, ["solve", str(task), "-o", str(tmp_path / "solved"), "--population", "1", "-q"])
    assert solve.exit_code == 1 and solve.output.startswith(f"error: {task}: optimizer.population: ")
    output = tmp_path / "out"
    result = runner.invoke(app, ["batch", str(folder), "-o", str(output), "-j", "1", "--population", "1", "-q"])
    assert result.exit_code == 1, result.output
    # The same rule (trajplan.task.with_overrides) gives the same message, in the task's row; nothing solved.
    assert _summary(output)["a"]["status"] == solve.output.strip()
    assert not (output / "a").exists()
    result = runner.invoke(
        app,
        ["batch", str(folder), "-o", str(output), "-j", "1", "--no-plots", "--population", "8", "--generations", "3"]
        + ["--no-refine", "-q"],
    )
    assert result.exit_code == 0, result.output
    stored = json.loads((output / "a" / RESULT_FILE).read_text())
    assert (stored["population"], stored["generations"]) == (8, 3)
    with h5py.File(output / "a" / "trajectory.h5") as f:
        assert not f["optimizer"].attrs["refine"] and len(f["optimizer/stages/knots"]) == 0


@pytest.mark.slow  # a worker process
def test_interrupt_keeps_finished_results_and_leaves_nothing_half_written(tmp_path: Path) -> None:
    folder = _tasks(tmp_path / "tasks", {f"t{k}": IBM_TASK.replace("seed = 11", f"seed = {k}") for k in range(4)})
    output = tmp_path / "out"
    jobs = plan_jobs(folder, output, plots=False)
    seen, started = [], []

    def interrupt_after_first(result: object) -> None:
        seen.append(result)
        raise KeyboardInterrupt  # what Ctrl-C raises in the client while it waits for results

    with local_workers(1) as workers:
        report = run_batch(jobs, workers, on_result=interrupt_after_first, on_start=started.append)
    assert report.interrupted and not report.terminated and len(seen) == 1 and seen[0].status == "ok"
    # One process, one job submitted at a time: when t0's result raised, nothing else had been handed out.
    assert [job.key for job in started] == ["t0"]
    assert [r.status for r in report.results] == ["ok", "not run", "not run", "not run"]
    write_summary(output, report.results)
    rows = _summary(output)
    _no_partial(output)
    assert [key for key, row in rows.items() if row["status"] == "ok"] == ["t0"]
    assert all(rows[key]["status"] == "not run: interrupted" for key in ("t1", "t2", "t3"))
    assert sorted(p.name for p in output.iterdir() if p.is_dir()) == ["t0"]  # no folder without its result
    _verify(output / "t0" / "trajectory.h5")


class _WorkerLostError(Exception):
    """What a test executor raises for a job whose worker died (BrokenProcessPool or KilledWorker in a real run)."""


class _LosesFirstAttempts(Executor):
    """Run each job at once in this process, but fail the first attempt of the jobs named in ``lose``."""

    def __init__(self, lose: set[str]) -> None:
        self.lose = lose

    def submit(self, fn, /, *args, **kwargs) -> Future:  # type: ignore[no-untyped-def]
        future: Future = Future()
        (job,) = args
        if job.attempt == 1 and job.key in self.lose:
            future.set_exception(_WorkerLostError(f"the worker of {job.key} was killed"))
        else:
            future.set_result(fn(*args, **kwargs))
        return future


def test_a_job_that_lost_its_worker_is_retried(tmp_path: Path) -> None:
    # The retry logic without processes (test_faults_batch.py kills a local worker, test_dask.py a Dask one).
    folder = _tasks(tmp_path / "tasks", {"a": IBM_TASK, "b": PLANAR_TASK})
    reference = run_batch(plan_jobs(folder, tmp_path / "reference", plots=False), _LosesFirstAttempts(set()))
    assert [r.status for r in reference.results] == ["ok", "ok"] and reference.retried == 0
    lossy = Workers(_LosesFirstAttempts({"b"}), (_WorkerLostError,), "a test executor")
    retried: list[tuple[str, int, str]] = []
    report = run_batch(
        plan_jobs(folder, tmp_path / "retried", plots=False),
        lossy,
        retries=1,
        on_retry=lambda job, err: retried.append((job.key, job.attempt, str(err))),
    )
    assert [(r.status, r.attempt) for r in report.results] == [("ok", 1), ("ok", 2)] and report.retried == 1
    assert retried == [("b", 2, "the worker of b was killed")]
    assert json.loads((tmp_path / "retried" / "b" / RESULT_FILE).read_text())["attempt"] == 2
    _assert_same_results(tmp_path / "reference", tmp_path / "retried", ["a", "b"])  # a retry changes no number
    given_up = run_batch(plan_jobs(folder, tmp_path / "given-up", plots=False), lossy, retries=0)
    assert given_up.results[1].status == "error" and given_up.results[1].message.startswith(
        "worker lost after 1 attempt(s): _WorkerLostError: the worker of b was killed"
    )
    assert not (tmp_path / "given-up" / "b").exists()


# J* of each thesis task: an independent optimum of the same models (tests/data/j_star.json names its source). The
# default solve (search, then refinement) must come within 0.3 % of it: measured 0.0-0.2 % on seed 0 with knots where
# the optimum switches for α = 1, the folded basins of example 4 (10.6 % on every seed before them) and 33 knots in
# the tasks of examples 3 (α = 0.3, 0.5: 0.30 % and 0.38 % at 17) and 4 (docs/results.md).
J_STAR = json.loads((Path(__file__).resolve().parents[1] / "data" / "j_star.json").read_text())["J_star"]
J_STAR_BOUND = 1.003


@pytest.mark.slow
def test_thesis_batch(tasks_dir: Path, tmp_path: Path) -> None:
    output = tmp_path / "thesis"
    result = runner.invoke(app, ["batch", str(tasks_dir / "thesis"), "-o", str(output), "--no-plots", "-q"])
    assert result.exit_code == 0, result.output
    rows = _summary(output)
    assert sorted(rows) == sorted(p.stem for p in (tasks_dir / "thesis").glob("*.toml"))
    for key, row in rows.items():
        assert row["status"] == "ok", (key, row["status"])
        _verify(output / key / "trajectory.h5")
    for key, star in J_STAR.items():
        J = float(rows[key]["J"])
        # J* rounds to 4 digits: a result may sit a hair below it, never 0.1 % below an optimum
        assert 0.999 * star <= J <= J_STAR_BOUND * star, (key, J, star)
