"""End to end: `trajplan batch --scheduler` on a Dask LocalCluster started here (2 worker processes on 127.0.0.1).

The same tasks solved locally and on the cluster give the same datasets bit for bit; a worker killed mid-task
costs a retry, not a result; an unreachable scheduler is an error that writes nothing. All slow: each test starts
worker processes or the cluster (and the unreachable scheduler takes its 5 s connection timeout).
"""

from __future__ import annotations

import json
import os
import shutil
import signal
import subprocess
import sys
import time
from collections.abc import Iterator
from pathlib import Path

import dask
import h5py
import numpy as np
import pytest
from distributed import Client, LocalCluster
from typer.testing import CliRunner

from trajplan.batch.jobs import RESULT_FILE, plan_jobs
from trajplan.batch.schedule import run_batch
from trajplan.batch.workers import CONNECT_TIMEOUT, cluster_workers
from trajplan.cli.app import app

ROOT = Path(__file__).resolve().parents[2]
ROBOTS = ROOT / "robots"

TASK = """
name = "t{k}"
robot = "{robot}"

[motion]
start = [0.0, 0.689]
goal = [0.433, -0.689]

[objective]
alpha = 0.5

[optimizer]
population = {population}
generations = {generations}
stall_generations = {generations}
samples = 21
refine = false  # the plumbing is under test here; the refinement, in tests/unit/plan/test_refine.py
seed = {k}
"""
N_TASKS = 4
# Seconds after which a wait for a subprocess's state fails the test: a guard against a hung command, never
# a deadline the machine must meet (each wait ends as soon as the state is reached).
GUARD = 300.0

runner = CliRunner()
pytestmark = pytest.mark.slow  # worker processes, a Dask cluster


def _tasks(folder: Path, robot: str, population: int = 12, generations: int = 5, n: int = N_TASKS) -> Path:
    folder.mkdir(parents=True, exist_ok=True)
    for k in range(n):
        text = TASK.format(k=k, robot=robot, population=population, generations=generations)
        (folder / f"t{k}.toml").write_text(text)
    return folder


def _datasets(path: Path) -> dict[str, np.ndarray]:
    found: dict[str, np.ndarray] = {}
    with h5py.File(path) as f:
        f.visititems(lambda name, item: found.setdefault(name, item[()]) if isinstance(item, h5py.Dataset) else None)
    return found


def _assert_same(a: Path, b: Path, n: int = N_TASKS) -> None:
    for k in range(n):
        first, second = _datasets(a / f"t{k}" / "trajectory.h5"), _datasets(b / f"t{k}" / "trajectory.h5")
        assert first.keys() == second.keys()
        for name in first:  # bit for bit: the seed fixes every number, whichever process solved it
            np.testing.assert_array_equal(first[name], second[name], err_msg=f"t{k}: {name}")


def _verify_all(output: Path, n: int = N_TASKS) -> None:
    for k in range(n):
        result = runner.invoke(app, ["verify", str(output / f"t{k}" / "trajectory.h5")])
        assert result.exit_code == 0, result.output


@pytest.fixture(scope="module")
def local_run(tmp_path_factory: pytest.TempPathFactory) -> tuple[Path, Path]:
    """The reference: the tasks solved on 2 local processes (before any cluster thread exists in this process)."""
    tmp = tmp_path_factory.mktemp("dask")
    folder = _tasks(tmp / "tasks", str(ROBOTS / "ibm7535.urdf"))
    output = tmp / "local"
    result = runner.invoke(app, ["batch", str(folder), "-o", str(output), "-j", "2", "--no-plots", "-q"])
    assert result.exit_code == 0, result.output
    return folder, output


@pytest.fixture(scope="module")
def cluster(local_run: tuple[Path, Path]) -> Iterator[LocalCluster]:
    # allowed-failures = 0: the scheduler gives a task up (KilledWorker) at its first lost worker, so the retry
    # under test is trajplan's own (--retries), not Dask's silent rescheduling.
    # Every port fresh: dashboard_address=None still starts the scheduler's HTTP server (its /health and
    # /metrics routes) on port 8787, and a taken 8787 then fails the test (a warning, an error here). Port 0
    # asks the system for a free one, on the loopback only; the scheduler and the workers' ports are 0 already.
    with dask.config.set({"distributed.scheduler.allowed-failures": 0}):
        cluster = LocalCluster(
            n_workers=2, processes=True, threads_per_worker=1, host="127.0.0.1", dashboard_address="127.0.0.1:0"
        )
    yield cluster
    cluster.close()


def test_cluster_run_equals_local_run(local_run: tuple[Path, Path], cluster: LocalCluster, tmp_path: Path) -> None:
    folder, local = local_run
    output = tmp_path / "cluster"
    result = runner.invoke(
        app, ["batch", str(folder), "-o", str(output), "--scheduler", cluster.scheduler_address, "--no-plots", "-q"]
    )
    assert result.exit_code == 0, result.output
    _assert_same(local, output)
    workers = {json.loads((output / f"t{k}" / RESULT_FILE).read_text())["worker"] for k in range(N_TASKS)}
    assert all(w.rsplit(":", 1)[1] != str(os.getpid()) for w in workers)  # solved in the worker processes
    assert (output / "summary.csv").is_file()


def test_shipped_robot_text(local_run: tuple[Path, Path], cluster: LocalCluster, tmp_path: Path) -> None:
    """With ``ship``, workers need no robot file: the URDF travels with the job. Without it, they read the path."""
    robot = tmp_path / "robots" / "ibm7535.urdf"
    robot.parent.mkdir()
    shutil.copy(ROBOTS / "ibm7535.urdf", robot)
    folder = _tasks(tmp_path / "tasks", "../robots/ibm7535.urdf")  # relative to the task, as tasks/thesis are
    shipped = plan_jobs(folder, tmp_path / "shipped", ship=True, plots=False)
    shared = plan_jobs(folder, tmp_path / "shared", plots=False)
    robot.rename(robot.with_suffix(".gone"))  # the workers' filesystem has no robot file now
    with cluster_workers(cluster.scheduler_address) as workers:
        report_shipped = run_batch(shipped, workers)
        report_shared = run_batch(shared, workers)
    assert [r.status for r in report_shipped.results] == ["ok"] * N_TASKS
    assert all(r.status == "error" and "ibm7535.urdf" in r.message for r in report_shared.results)
    assert not (tmp_path / "shared").exists()
    robot.with_suffix(".gone").rename(robot)
    _assert_same(local_run[1], tmp_path / "shipped")
    _verify_all(tmp_path / "shipped")  # the result names the client's robot path, not the worker's scratch copy
    with h5py.File(tmp_path / "shipped" / "t0" / "trajectory.h5") as f:
        assert f.attrs["robot_path"] == str(robot.resolve())


def _freeze_a_busy_worker(client: Client, pids: dict[str, int], process: subprocess.Popen[str]) -> int:
    """Stop (SIGSTOP) a worker that the scheduler says holds a task, and return its pid.

    A stopped worker can neither finish its task nor give it away (work stealing needs its answer), so once the
    scheduler lists a task on it after the stop, the task is lost when the worker is killed. A worker seen busy
    that turns out idle once stopped (its last task finished in between) is resumed and the search goes on.
    """
    # The guard only turns a hung batch into a failure; the search ends as soon as a busy worker is caught.
    guard = time.monotonic() + GUARD
    while process.poll() is None and time.monotonic() < guard:
        for address in [address for address, keys in client.processing().items() if keys]:
            os.kill(pids[address], signal.SIGSTOP)
            if client.processing().get(address):
                return pids[address]
            os.kill(pids[address], signal.SIGCONT)
        time.sleep(0.01)
    raise AssertionError("no worker was caught running a task")


# Slow (a batch command, a worker killed and restarted: ~10 s): the retry logic itself is checked in the default
# run, without processes, by tests/feature/test_batch.py::test_a_job_that_lost_its_worker_is_retried.
@pytest.mark.filterwarnings("ignore::ResourceWarning")  # the killed worker's sockets, closed by the scheduler
def test_killed_worker_is_retried(cluster: LocalCluster, tmp_path: Path) -> None:
    n = 6  # the first busy worker is caught while most of the tasks are still to be solved
    folder = _tasks(tmp_path / "tasks", str(ROBOTS / "ibm7535.urdf"), population=40, generations=40, n=n)
    reference = tmp_path / "reference"
    result = runner.invoke(app, ["batch", str(folder), "-o", str(reference), "-j", "2", "--no-plots", "-q"])
    assert result.exit_code == 0, result.output
    output = tmp_path / "cluster"
    command = [sys.executable, "-m", "trajplan", "batch", str(folder), "-o", str(output), "--no-plots"]
    command += ["--scheduler", cluster.scheduler_address]
    with Client(cluster.scheduler_address, set_as_default=False) as client:
        pids = client.run(os.getpid)
        with subprocess.Popen(command, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True) as process:
            os.kill(_freeze_a_busy_worker(client, pids, process), signal.SIGKILL)
            _, stderr = process.communicate(timeout=GUARD)
    assert process.returncode == 0, stderr
    # The batch keeps one job per worker thread on the cluster, so the killed worker held one task: it alone is
    # resubmitted.
    attempts = [json.loads((output / f"t{k}" / RESULT_FILE).read_text())["attempt"] for k in range(n)]
    assert sorted(attempts) == [1] * (n - 1) + [2], attempts
    assert stderr.count("lost its worker") == 1, stderr  # the client's line for the resubmission
    _assert_same(reference, output, n)  # the retried task gives the same numbers as an undisturbed run
    _verify_all(output, n)
    assert not [p for p in output.rglob("*") if p.name.endswith((".partial", ".old"))]


def test_unreachable_scheduler(local_run: tuple[Path, Path], tmp_path: Path) -> None:
    folder, _ = local_run
    output = tmp_path / "out"
    result = runner.invoke(app, ["batch", str(folder), "-o", str(output), "--scheduler", "tcp://127.0.0.1:1"])
    assert result.exit_code == 1, result.output
    # The message names trajplan's own connect timeout (not Dask's 30 s default); how long it took is not
    # checked, since a busy machine may stretch any wait.
    assert result.output.startswith(
        f"error: cannot reach the Dask scheduler at tcp://127.0.0.1:1 within {CONNECT_TIMEOUT:g} s"
    )
    assert not output.exists()
