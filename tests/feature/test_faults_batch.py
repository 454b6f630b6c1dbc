"""End to end: `trajplan batch` under signals, killed processes and an output folder that takes no more results.

Each test starts the command as a subprocess and steers it by what it prints on stderr (without a terminal: a
``start <task>`` line when a solve starts, a ``[k/n]`` line when one ends) and by freezing its workers
(SIGSTOP): a frozen worker cannot finish its solve, so the state a test acts on is the one it observed, however
fast or slow the machine. The local workers are the grandchildren of the command (it starts them through a
forkserver); they are found in /proc (Linux).
"""

from __future__ import annotations

import csv
import errno
import json
import os
import queue
import signal
import subprocess
import sys
import threading
import time
from collections.abc import Callable, Iterator
from concurrent.futures import Executor, Future
from pathlib import Path
from typing import IO

import h5py
import pytest
from data import task_text
from typer.testing import CliRunner

from trajplan.batch.jobs import RESULT_FILE, plan_jobs
from trajplan.batch.schedule import run_batch
from trajplan.batch.workers import Workers
from trajplan.cli.app import app

# Seconds after which a wait for a subprocess's state fails the test: a guard against a hung command, never
# a deadline the machine must meet (each wait ends as soon as the state is reached).
GUARD = 300.0
# A solve of a second or so (no refinement): long enough to be caught running, short enough for the tests.
TASK = task_text("ibm-small.toml").replace("population = 20\ngenerations = 15", "population = 40\ngenerations = 40")
TASK = TASK.replace("seed = 7", "refine = false\nstall_generations = 40\nseed = {k}")

runner = CliRunner()


def _tasks(folder: Path, n: int) -> Path:
    folder.mkdir(parents=True)
    for k in range(n):
        (folder / f"t{k}.toml").write_text(TASK.format(k=k))
    return folder


def _summary(output: Path) -> dict[str, dict[str, str]]:
    with (output / "summary.csv").open() as f:
        return {row["task"]: row for row in csv.DictReader(f)}


def _parent(pid: int) -> int | None:
    """The parent pid of ``pid`` from /proc, or None when the process has ended (or is a zombie)."""
    try:
        text = Path(f"/proc/{pid}/stat").read_text()
    except OSError:
        return None
    # After the command, in parentheses (it may hold spaces), come the state and the parent's pid.
    state, ppid = text.rsplit(")", 1)[1].split()[:2]
    return None if state == "Z" else int(ppid)


def _children(pid: int) -> list[int]:
    found = []
    for stat in Path("/proc").glob("[0-9]*/stat"):
        if _parent(int(stat.parent.name)) == pid:
            found.append(int(stat.parent.name))
    return found


def _workers(client: int) -> list[int]:
    """The command's worker processes: the children of its forkserver, itself a child of the command."""
    return [pid for child in _children(client) for pid in _children(child)]


def _wait_until_gone(pids: list[int]) -> None:
    guard = time.monotonic() + GUARD
    while any(_parent(pid) is not None for pid in pids):
        assert time.monotonic() < guard, [pid for pid in pids if _parent(pid) is not None]
        time.sleep(0.05)


class _Command:
    """`trajplan batch` in a subprocess, with its stderr read line by line as it comes."""

    def __init__(self, *args: str) -> None:
        # A shell starts a background job with SIGINT ignored, Python then installs no handler and the command
        # would never see the signal: give it SIGINT's default, as a terminal's Ctrl-C finds it.
        self.process = subprocess.Popen(
            [sys.executable, "-m", "trajplan", "batch", *args],
            stdout=subprocess.PIPE,
            stderr=subprocess.PIPE,
            text=True,
            preexec_fn=lambda: signal.signal(signal.SIGINT, signal.SIG_DFL),
        )
        self.lines: queue.Queue[str | None] = queue.Queue()
        self.seen: list[str] = []
        threading.Thread(target=self._read, args=(self.process.stderr,), daemon=True).start()

    def _read(self, stream: IO[str]) -> None:
        for line in stream:
            self.lines.put(line)
        self.lines.put(None)

    def next_line(self) -> str:
        # The timeout only turns a hung command into a failure; the wait ends at the line, however slow the machine.
        line = self.lines.get(timeout=GUARD)
        assert line is not None, f"the command ended early:\n{''.join(self.seen)}"
        self.seen.append(line)
        return line

    def wait_for(self, text: str) -> str:
        """Read stderr up to the first line that contains ``text``, and return that line."""
        while text not in (line := self.next_line()):
            pass
        return line

    def finish(self) -> tuple[int, str, str]:
        """Wait for the end; return the exit code, the whole stderr and stdout."""
        stdout = self.process.stdout.read()
        while (line := self.lines.get(timeout=GUARD)) is not None:  # to the end, before the pipes are closed
            self.seen.append(line)
        self.process.wait(timeout=GUARD)
        return self.process.returncode, "".join(self.seen), stdout


@pytest.fixture
def command() -> Iterator[list[_Command]]:
    """Started commands, killed (with their workers) if a test fails midway."""
    started: list[_Command] = []
    yield started
    for c in started:
        if c.process.poll() is None:
            workers = _workers(c.process.pid)
            c.process.kill()
            for pid in workers:
                os.kill(pid, signal.SIGKILL)
            c.process.wait()
        c.process.stdout.close()
        c.process.stderr.close()


def _freeze(pids: list[int]) -> None:
    for pid in pids:
        os.kill(pid, signal.SIGSTOP)


def _thaw(pids: list[int]) -> None:
    for pid in pids:
        os.kill(pid, signal.SIGCONT)


def _named(notice: str) -> set[str]:
    """The tasks a stop notice names: "…: t2 (seed 2), t3 (seed 3)" → {"t2", "t3"}."""
    return {part.rsplit(" ", 1)[-1].lstrip("(") for part in notice.split(" (seed ")[:-1]}


# ~6 s (a command, its pool, two or three solves); the default run keeps one test of each signal path.
@pytest.mark.slow  # a command and its workers, a signal (~3 s)
def test_first_sigint_lets_the_running_solve_finish_and_starts_no_more(tmp_path: Path, command: list[_Command]) -> None:
    n = 6
    folder, output = _tasks(tmp_path / "tasks", n), tmp_path / "out"
    batch = _Command(str(folder), "-o", str(output), "-j", "1", "--no-plots")
    command.append(batch)
    batch.wait_for("start t1 ")  # t0 is done, t1 handed to the one worker
    workers = _workers(batch.process.pid)
    _freeze(workers)  # t1 cannot end while the SIGINT is handled (nor can t2 start)
    try:
        batch.process.send_signal(signal.SIGINT)
        notice = batch.wait_for("interrupted: starting no more solves")
    finally:
        _thaw(workers)
    # The running solve is named, and it is the only one: nothing else is queued on a worker.
    (running,) = _named(notice)
    assert f"waiting for the 1 running to finish (Ctrl-C again stops them at once): {running} (seed " in notice
    code, stderr, stdout = batch.finish()
    assert code == 130, stderr
    assert "error: interrupted (SIGINT): " in stderr
    last = int(running[1:])
    rows = _summary(output)
    assert [rows[f"t{k}"]["status"] for k in range(n)] == ["ok"] * (last + 1) + ["not run: interrupted"] * (
        n - last - 1
    )
    assert sorted(p.name for p in output.iterdir() if p.is_dir()) == [f"t{k}" for k in range(last + 1)]
    assert all((output / f"t{k}" / RESULT_FILE).is_file() for k in range(last + 1))  # the running one was written
    assert not [p for p in output.rglob("*") if p.name.endswith((".partial", ".old"))]
    assert f"t{last}" in stdout  # the table of what finished


@pytest.mark.slow  # a command and its workers, signals (~3 s; SIGTERM ~10 s)
@pytest.mark.parametrize(
    ("signals", "code"),
    [
        ((signal.SIGINT, signal.SIGINT), 130),  # ~6 s
        ((signal.SIGTERM,), 143),  # ~10 s (up to 25 s on a busy machine)
    ],
)
def test_second_sigint_or_sigterm_terminates_the_workers(
    tmp_path: Path, command: list[_Command], signals: tuple[int, ...], code: int
) -> None:
    n = 6
    folder, output = _tasks(tmp_path / "tasks", n), tmp_path / "out"
    batch = _Command(str(folder), "-o", str(output), "-j", "2", "--no-plots")
    command.append(batch)
    batch.wait_for("[1/6] ok ")
    workers = _workers(batch.process.pid)
    assert len(workers) == 2
    _freeze(workers)  # mid-solve: only a kill ends them now (SIGKILL also ends a stopped process)
    for signum in signals[:-1]:
        batch.process.send_signal(signum)
        batch.wait_for("interrupted: starting no more solves")
    batch.process.send_signal(signals[-1])
    running = _named(batch.wait_for("stopping now: terminating "))
    returncode, stderr, stdout = batch.finish()
    assert returncode == code, stderr
    assert f"error: interrupted ({signal.Signals(signals[-1]).name}): " in stderr
    _wait_until_gone(workers)  # the frozen workers were killed, not left behind
    rows = _summary(output)
    # Two workers, but one may be between two jobs when they are frozen (it had just sent its result): 1 or 2 run.
    assert sorted(rows) == [f"t{k}" for k in range(n)] and 1 <= len(running) <= 2, running
    for key, row in rows.items():
        if key in running:
            assert row["status"] == "not run: stopped while solving", (key, row)
        else:
            assert row["status"] in ("ok", "not run: interrupted"), (key, row)
        assert (row["status"] == "ok") == (output / key).exists(), (key, row)  # a folder only for a result
    ok = [key for key, row in rows.items() if row["status"] == "ok"]
    assert len(ok) + len(running) + [row["status"] for row in rows.values()].count("not run: interrupted") == n
    assert ok and not [p for p in output.rglob("*") if p.name.endswith((".partial", ".old"))]
    assert "not run: stopped while solving" in stdout


@pytest.mark.slow  # ~12 s (up to 40 s on a busy machine): a command, six solves and a retry
def test_a_killed_worker_costs_only_its_job(tmp_path: Path, command: list[_Command]) -> None:
    n = 6
    folder, output = _tasks(tmp_path / "tasks", n), tmp_path / "out"
    batch = _Command(str(folder), "-o", str(output), "-j", "2", "--no-plots")
    command.append(batch)
    batch.wait_for("[1/6] ok ")
    victim, *_ = workers = _workers(batch.process.pid)
    assert len(workers) == 2
    # Frozen, the victim keeps the job it holds; had it just finished one, the client gives it the next, which
    # it keeps. Two more results come meanwhile (one may be the victim's last), so the other worker goes on.
    _freeze([victim])
    batch.wait_for("[3/6] ")
    os.kill(victim, signal.SIGKILL)
    code, stderr, _ = batch.finish()
    assert code == 0, stderr
    _wait_until_gone([victim])
    attempts = {f"t{k}": json.loads((output / f"t{k}" / RESULT_FILE).read_text())["attempt"] for k in range(n)}
    retried = [key for key, attempt in attempts.items() if attempt == 2]
    # Only the victim's job is solved again; the job the other worker ran at that moment, and the queued ones,
    # run once (one pool of two processes fails both running jobs when one process dies, and the queued ones).
    assert len(retried) == 1 and sorted(attempts.values()) == [1] * (n - 1) + [2], attempts
    assert stderr.count("lost its worker") == 1 and f"retry: {retried[0]} (seed " in stderr, stderr
    assert all(row["status"] == "ok" for row in _summary(output).values())
    result = runner.invoke(app, ["verify", str(output / retried[0] / "trajectory.h5")])
    assert result.exit_code == 0, result.output


# ~5 s: a command and its pool
@pytest.mark.slow  # a command and its workers, killed (~2 s)
def test_workers_exit_when_the_client_is_killed(tmp_path: Path, command: list[_Command]) -> None:
    folder, output = _tasks(tmp_path / "tasks", 6), tmp_path / "out"
    batch = _Command(str(folder), "-o", str(output), "-j", "2", "--no-plots")
    command.append(batch)
    batch.wait_for("start t1 ")
    descendants = _children(batch.process.pid)
    descendants += [pid for child in descendants for pid in _children(child)]
    assert len(_workers(batch.process.pid)) == 2 and len(descendants) >= 3  # the forkserver, two workers
    batch.process.kill()  # kill -9: the client can clean nothing up
    batch.process.wait()
    _wait_until_gone(descendants)  # no orphan goes on solving the queued tasks


@pytest.fixture
def read_only(tmp_path: Path) -> Iterator[tuple[Path, Callable[[], None]]]:
    """A folder and a function that makes it read-only: as root (who ignores permissions), a tmpfs remounted ro."""
    folder = tmp_path / "mnt"
    folder.mkdir()
    if os.geteuid() != 0:
        yield folder, lambda: folder.chmod(0o555)
        folder.chmod(0o755)
        return
    subprocess.run(["mount", "-t", "tmpfs", "-o", "size=16m", "tmpfs", str(folder)], check=True)
    try:
        yield folder, lambda: subprocess.run(["mount", "-o", "remount,ro", str(folder)], check=True)
    finally:
        subprocess.run(["umount", "-l", str(folder)], check=True)


def test_read_only_output_is_an_error_line_before_any_solve(
    tmp_path: Path, read_only: tuple[Path, Callable[[], None]]
) -> None:
    folder, make_read_only = read_only
    make_read_only()
    tasks = _tasks(tmp_path / "tasks", 2)
    for output in (folder, folder / "new"):  # the folder itself, or one to create in it
        result = runner.invoke(app, ["batch", str(tasks), "-o", str(output)])
        assert result.exit_code == 1, result.output
        assert result.output.startswith(f"error: {output}: output: expected a writable folder, got ")
        assert len(result.output.splitlines()) == 1 and isinstance(result.exception, SystemExit)  # no traceback
    assert not list(folder.iterdir())


@pytest.mark.slow  # ~7 s (up to 15 s on a busy machine): a command, its pool, two solves
def test_output_turning_read_only_stops_the_batch_with_an_error_line(
    tmp_path: Path, read_only: tuple[Path, Callable[[], None]], command: list[_Command]
) -> None:
    folder, make_read_only = read_only
    output = folder / "out"
    batch = _Command(str(_tasks(tmp_path / "tasks", 6)), "-o", str(output), "-j", "1", "--no-plots")
    command.append(batch)
    batch.wait_for("start t1 ")
    workers = _workers(batch.process.pid)
    _freeze(workers)  # t1 is being solved: its folder is written after the output became read-only
    try:
        make_read_only()
    finally:
        _thaw(workers)
    code, stderr, stdout = batch.finish()
    assert code == 1, stderr
    assert "Traceback" not in stderr, stderr
    # The first solve that found the folder read-only (t1, or t2 if t1 ended before the freeze) is an error
    # row; after it, nothing more is started.
    (failed,) = [line for line in stderr.splitlines() if line.startswith("[") and "] error: " in line]
    key = failed.split()[2]
    last = int(key[1:])
    assert f"{key} (seed {last}): {output / key}: output: expected a writable folder with free space" in failed
    assert "stopped: the output takes no more results: starting no more solves" in stderr
    # The summary cannot be written either: one line says so; the table of what finished is on stdout.
    lines = stderr.splitlines()
    assert f"error: {output / 'summary.csv'}: summary: expected a writable folder with free space, got " in stderr
    assert lines[-1].startswith(f"error: {output / key}: output: ")
    assert lines[-1].endswith(f"; {6 - last - 1} solve(s) not run")
    table = {line.split()[0]: line for line in stdout.splitlines()[1:7]}
    assert all(table[f"t{k}"].endswith(" ok") for k in range(last))
    assert " error: " in table[key]
    assert all(table[f"t{k}"].endswith("not run: interrupted") for k in range(last + 1, 6))
    assert sorted(p.name for p in output.iterdir()) == [f"t{k}" for k in range(last)]


@pytest.mark.slow  # a batch's worker process
def test_result_json_carries_the_solver_wall_time(tmp_path: Path) -> None:
    folder = tmp_path / "tasks"
    folder.mkdir()
    (folder / "small.toml").write_text(task_text("ibm-small.toml"))  # with its refinement: about a second
    output = tmp_path / "out"
    result = runner.invoke(app, ["batch", str(folder), "-o", str(output), "-j", "1", "--no-plots", "-q"])
    assert result.exit_code == 0, result.output
    stored = json.loads((output / "small" / RESULT_FILE).read_text())["wall_time"]
    with h5py.File(output / "small" / "trajectory.h5") as f:
        solver = float(f["optimizer"].attrs["wall_time"])
    # The job's time holds the solver's and the robot's reading (loaded once when the worker started): never less
    # than the solver's, never 0. (No bound from above: a wall-clock ratio fails on a loaded machine.)
    assert 0.0 < solver <= stored, (stored, solver)
    assert float(_summary(output)["small"]["wall_time"]) == stored


def test_a_stop_before_the_first_job_runs_nothing(tmp_path: Path) -> None:
    from trajplan.batch.workers import Stop, local_workers

    jobs = plan_jobs(_tasks(tmp_path / "tasks", 2), tmp_path / "out", plots=False)
    stop = Stop()
    stop.finish.set()
    with local_workers(1) as workers:
        report = run_batch(jobs, workers, stop=stop)
    assert report.interrupted and [r.status for r in report.results] == ["not run", "not run"]
    assert not (tmp_path / "out").exists()


class _Inline(Executor):
    """Run each job at once, in this process (so that a patched writer applies)."""

    def submit(self, fn, /, *args, **kwargs) -> Future:  # type: ignore[no-untyped-def]
        future: Future = Future()
        try:
            future.set_result(fn(*args, **kwargs))
        except Exception as err:  # noqa: BLE001 - handed to the batch as a worker would
            future.set_exception(err)
        return future


def _failing_writer(monkeypatch: pytest.MonkeyPatch, error: BaseException, after: int) -> None:
    """Make every result folder after the first ``after`` fail with ``error``, as a full disk would."""
    from trajplan.batch import jobs as batch

    calls: list[Path] = []

    def write_result(folder: Path, *args: object, **kwargs: object) -> Path:
        calls.append(folder)
        if len(calls) > after:
            raise error
        return real(folder, *args, **kwargs)

    real = batch.write_result
    monkeypatch.setattr(batch, "write_result", write_result)


def test_a_full_disk_stops_the_batch_with_the_error_line(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    # ENOSPC in the middle of a batch: without root (for a tiny tmpfs) and without h5py's own failure modes on a
    # full disk (trajplan.output's business), the writer is patched to fail the way the filesystem does.
    _failing_writer(monkeypatch, OSError(errno.ENOSPC, os.strerror(errno.ENOSPC)), after=1)
    output = tmp_path / "out"
    jobs = plan_jobs(_tasks(tmp_path / "tasks", 4), output, plots=False)
    stops: list[tuple[bool, list[str]]] = []
    workers = Workers(_Inline(), (), "in this process", lambda: 1)
    report = run_batch(jobs, workers, on_stop=lambda now, running: stops.append((now, [j.key for j in running])))
    expected = f"{output / 't1'}: output: expected a writable folder with free space, got No space left on device"
    assert [r.status for r in report.results] == ["ok", "error", "not run", "not run"]
    assert report.results[1].message == expected and report.results[1].write_failed
    assert report.write_error == expected and not report.interrupted and stops == [(False, [])]
    assert sorted(p.name for p in output.iterdir()) == ["t0"]


def test_a_bug_in_one_job_is_its_row_not_the_end_of_the_batch(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    _failing_writer(monkeypatch, RuntimeError("Can't decrement id ref count"), after=1)
    jobs = plan_jobs(_tasks(tmp_path / "tasks", 2), tmp_path / "out", plots=False)
    report = run_batch(jobs, Workers(_Inline(), (), "in this process", lambda: 1))
    assert [r.status for r in report.results] == ["ok", "error"] and not report.write_error
    assert (
        report.results[1].message == "unexpected RuntimeError (a bug: please report it): Can't decrement id ref count"
    )
