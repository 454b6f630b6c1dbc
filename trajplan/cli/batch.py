"""`trajplan batch`: a folder of tasks on local processes or a Dask cluster, with its live display."""

from __future__ import annotations

import os
import signal
import time
import warnings
from pathlib import Path
from typing import TYPE_CHECKING, Annotated

import typer

from trajplan.cli.app import (
    EXIT_INFEASIBLE,
    EXIT_INPUT,
    GENERATIONS_HELP,
    KNOTS_HELP,
    POPULATION_HELP,
    REFINE_OPTION,
    app,
    reported,
)
from trajplan.errors import InputError

if TYPE_CHECKING:
    from rich.progress import Progress

    from trajplan.batch.jobs import Job
    from trajplan.batch.summary import RunResult
    from trajplan.batch.workers import Stop


@app.command()
def batch(
    directory: Annotated[Path, typer.Argument(help="Folder of task files (searched recursively).", show_default=False)],
    output: Annotated[Path, typer.Option("--output", "-o", help="Folder for the results and the summary.")] = Path(
        "outputs"
    ),
    jobs: Annotated[
        int | None,
        typer.Option("--jobs", "-j", min=1, help="Local worker processes (default: the number of cores)."),
    ] = None,
    runs: Annotated[int, typer.Option(min=1, help="Solves per task, with seeds seed, seed+1, …")] = 1,
    seed: Annotated[
        int | None, typer.Option(min=0, help="First seed (default: each task's optimizer.seed, 0 if it has none).")
    ] = None,
    resume: Annotated[
        bool,
        typer.Option("--resume", help="Skip tasks whose complete result matches the task (default: solve all)."),
    ] = False,
    scheduler: Annotated[
        str | None,
        typer.Option(help="Run on the Dask cluster of this scheduler, tcp://HOST:PORT (default: local processes)."),
    ] = None,
    ship: Annotated[
        bool,
        typer.Option(
            "--ship",
            help="Send each robot's URDF text with its jobs, for workers without the files (default: send paths).",
        ),
    ] = False,
    plots: Annotated[bool, typer.Option("--plots/--no-plots", help="Draw each result's figures.")] = True,
    population: Annotated[int | None, typer.Option(help=POPULATION_HELP.replace(" (", ", for every task ("))] = None,
    generations: Annotated[int | None, typer.Option(help=GENERATIONS_HELP.replace(" (", ", for every task ("))] = None,
    knots: Annotated[int | None, typer.Option(help=KNOTS_HELP.replace(" (", ", for every task (", 1))] = None,
    refine: Annotated[bool | None, REFINE_OPTION] = None,
    retries: Annotated[
        int | None,
        typer.Option(min=0, help="Resubmissions of a job whose worker was lost (default: 1).", show_default=False),
    ] = None,
    quiet: Annotated[
        bool, typer.Option("--quiet", "-q", help="No progress display, no table (default: both shown).")
    ] = False,
) -> None:
    """Solve every task under DIRECTORY; write one folder per task and summary.csv / summary.md.

    Ctrl-C starts no more solves and lets the running ones finish; a second Ctrl-C, or SIGTERM, stops them at
    once. Either way the summary of what finished is written, and the exit code is 130 (SIGINT) or 143 (SIGTERM).
    """
    from trajplan.batch.jobs import plan_jobs
    from trajplan.batch.schedule import DEFAULT_RETRIES, run_batch
    from trajplan.batch.summary import prepare_output, summary_rows, summary_table, write_summary
    from trajplan.batch.workers import SchedulerError, Stop, cluster_workers, local_workers, stop_on_signals

    if not directory.is_dir():
        typer.echo(f"error: {directory}: expected a folder of task files", err=True)
        raise typer.Exit(code=EXIT_INPUT)
    retries = DEFAULT_RETRIES if retries is None else retries
    stop = Stop()
    # From here on, Ctrl-C and SIGTERM only set `stop`: the batch decides what to cut short, and always ends
    # with the summary of what finished and its exit code, never a KeyboardInterrupt traceback.
    with stop_on_signals(stop):
        given = dict(population=population, generations=generations, knots=knots, refine=refine)
        overrides = {k: v for k, v in given.items() if v is not None}
        # The same checks as `solve` (trajplan.task.with_overrides): a bad value is an error row of each task.
        with reported():  # a batch whose result folders would nest is refused before anything starts
            planned = plan_jobs(directory, output, runs=runs, seed=seed, ship=ship, plots=plots, overrides=overrides)
        if not planned:
            typer.echo(f"error: {directory}: expected *.toml task files, found none", err=True)
            raise typer.Exit(code=EXIT_INPUT)
        warm_up = next((job.task.robot_path for job in planned if job.task is not None), None)
        display = _BatchDisplay(len(planned), stop, quiet, retries)
        try:
            # Connect (or start the pool) before creating anything: an unreachable scheduler writes nothing.
            pool = cluster_workers(scheduler) if scheduler else local_workers(jobs or os.cpu_count() or 1, warm_up)
            with pool as workers, warnings.catch_warnings(record=True) as caught, display:
                warnings.simplefilter("always")  # shown after the display, not through it
                prepare_output(output)
                report = run_batch(
                    planned,
                    workers,
                    resume=resume,
                    retries=retries,
                    stop=stop,
                    on_start=display.started,
                    on_result=display.finished,
                    on_retry=display.retrying,
                    on_stop=display.stopping,
                )
        except (SchedulerError, InputError) as err:
            typer.echo(f"error: {err}", err=True)
            raise typer.Exit(code=EXIT_INPUT) from err
        if not quiet:
            for warning in caught:
                typer.echo(f"warning: {warning.message}", err=True)
        not_run = sum(r.status == "not run" for r in report.results)
        summary_error = None
        try:
            csv_path, md_path = write_summary(output, report.results)
        except InputError as err:  # the results written so far stay; only the table is missing
            summary_error = err
        if not quiet:
            typer.echo(summary_table(summary_rows(report.results)), nl=False)
            written = f"{csv_path}, {md_path}" if summary_error is None else "no summary written"
            typer.echo(
                f"{len(report.results)} solves ({report.reused} reused, {report.retried} retried), "
                f"{len(report.failed) - not_run} failed, {not_run} not run; {written}"
            )
    if summary_error is not None:
        typer.echo(f"error: {summary_error}", err=True)
    if report.write_error:
        typer.echo(f"error: {report.write_error}; {not_run} solve(s) not run", err=True)
    if stop.signals:
        signum = signal.SIGTERM if signal.SIGTERM in stop.signals else signal.SIGINT
        finished = sum(r.status != "not run" for r in report.results)
        typer.echo(
            f"error: interrupted ({signal.Signals(signum).name}): {finished} finished, {not_run} not run; "
            f"results in {output} (run again with --resume)",
            err=True,
        )
        raise typer.Exit(code=128 + signum)
    if summary_error is not None or report.write_error:
        raise typer.Exit(code=EXIT_INPUT)
    if report.failed:
        raise typer.Exit(code=EXIT_INPUT if any(r.status == "error" for r in report.failed) else EXIT_INFEASIBLE)


class _BatchDisplay:
    """What a batch shows on stderr: a live display on a terminal, one line per event otherwise (pipes, logs).

    Live: done/total, failed so far, elapsed time, ETA, and the tasks running now; failures, retries and a
    task's warnings are printed above it when the task ends, once per task, so they never cut into it. Without a
    terminal: a ``start`` line when a solve starts and a ``[k/n]`` line when it ends. ``quiet`` shows only what
    answers the user (Ctrl-C): the notice that the batch is stopping.
    """

    def __init__(self, total: int, stop: Stop, quiet: bool, retries: int) -> None:
        from rich.console import Console

        self.console = Console(stderr=True, quiet=quiet, highlight=False, soft_wrap=True)
        self.live = self.console.is_terminal and not quiet
        self.total, self.stop, self.quiet, self.attempts = total, stop, quiet, retries + 1
        self.done = self.failed = self.solved = 0
        self.running: dict[tuple[str, int], str] = {}
        self.warned: set[tuple[str, str]] = set()
        self.first_start: float | None = None
        self.end: float | None = None  # projected, from the rate of the solves finished so far
        self.progress: Progress | None = None

    def __enter__(self) -> _BatchDisplay:
        if self.live:
            self.progress = _live_progress(self)
            self.progress.start()
            self.bar = self.progress.add_task("solves", total=self.total, failed=0)
        return self

    def __exit__(self, *exc: object) -> None:
        if self.progress is not None:
            self.progress.stop()

    def _print(self, text: str, style: str | None = None) -> None:
        self.console.print(text, style=style, markup=False, highlight=False)

    def _refresh(self) -> None:
        if self.progress is not None:
            self.progress.update(self.bar, completed=self.done, failed=self.failed)

    def eta(self) -> str:
        """The time left, at the rate of the solves finished so far ("-" before the first)."""
        if self.end is None:
            return "-"
        left = max(0, round(self.end - time.monotonic()))
        return f"{left // 3600}:{left // 60 % 60:02d}:{left % 60:02d}"

    def running_line(self) -> str:
        return f"running: {', '.join(self.running.values())}" if self.running else ""

    def started(self, job: Job) -> None:
        now = time.monotonic()
        self.first_start = now if self.first_start is None else self.first_start
        self.running[(job.key, job.run)] = label = f"{job.key} (seed {job.seed})"
        if not self.live:
            self._print(f"start {label}")
        self._refresh()

    def finished(self, result: RunResult) -> None:
        label = self.running.pop((result.key, result.run), f"{result.key} (seed {result.seed})")
        self.done += 1
        self.failed += result.status != "ok"
        if self.first_start is not None and result.status != "not run":  # solved here, not reused
            now = time.monotonic()
            self.solved += 1
            self.end = now + (self.total - self.done) * (now - self.first_start) / self.solved
        if result.status == "ok":
            ratio = result.J / result.reference_J if result.reference_J == result.reference_J else None
            shown = f"T = {result.T:.4g} s, J = {result.J:.4g}" + (f" ({ratio:.4g} of J_ref)" if ratio else "")
            line, style = f"ok {label}: {shown}, {result.wall_time:.1f} s", None
        else:
            line, style = f"{result.status}: {label}: {result.message}", "red"
        if not self.live:
            self._print(f"[{self.done}/{self.total}] {line}; {self.failed} failed, ETA {self.eta()}", style)
        elif result.status != "ok":
            self._print(line, style)
        for message in result.warnings:
            if (result.key, message) not in self.warned:
                self.warned.add((result.key, message))
                self._print(f"warning: {result.key}: {message}", "yellow")
        self._refresh()

    def retrying(self, job: Job, err: BaseException) -> None:
        label = self.running.pop((job.key, job.run), f"{job.key} (seed {job.seed})")
        self._print(f"retry: {label} lost its worker ({type(err).__name__}); attempt {job.attempt} of {self.attempts}")
        self._refresh()

    def stopping(self, now: bool, running: list[Job]) -> None:
        names = ", ".join(f"{job.key} (seed {job.seed})" for job in running)
        if now:
            text = f"stopping now: terminating {len(running)} running solve(s)" + (f": {names}" if names else "")
        else:
            why = "interrupted" if self.stop.signals else "stopped: the output takes no more results"
            text = f"{why}: starting no more solves"
            if running:
                text += f", waiting for the {len(running)} running to finish (Ctrl-C again stops them at once): {names}"
        if self.quiet:
            typer.echo(text, err=True)
        else:
            self._print(text, "bold")


def _live_progress(display: _BatchDisplay) -> Progress:
    """A rich Progress on the display's console: done/total, failed, elapsed, ETA, and the tasks running now."""
    from rich.progress import BarColumn, MofNCompleteColumn, Progress, ProgressColumn, TextColumn, TimeElapsedColumn
    from rich.text import Text

    class _Eta(ProgressColumn):
        def render(self, task: object) -> Text:  # each refresh: the ETA counts down between results
            return Text(f"ETA {display.eta()}", style="progress.remaining")

    class _Progress(Progress):
        def get_renderables(self):  # noqa: ANN202 - rich's extension point for what the display shows
            yield self.make_tasks_table(self.tasks)
            line = display.running_line()
            if line:
                yield Text(line, no_wrap=True, overflow="ellipsis")

    columns = (
        TextColumn("[bold]solves"),
        BarColumn(),
        MofNCompleteColumn(),
        TextColumn("{task.fields[failed]} failed"),
        TimeElapsedColumn(),
        _Eta(),
    )
    return _Progress(*columns, console=display.console, transient=True)
