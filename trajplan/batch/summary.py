"""Many results → summary rows, and the summary tables of a batch as CSV and Markdown text (pure functions).

One row per task: its best run's figures, the best, median and worst J over its runs, and the published result it
is compared with. Nothing here runs a solve or writes a file: `trajplan.batch` collects the `RunResult` rows and
writes the tables with `trajplan.output.write_text`.
"""

from __future__ import annotations

import csv
import io
import os
import statistics
import tempfile
from collections.abc import Iterable, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Literal

from trajplan.errors import InputError, OutputError
from trajplan.io.atomic import write_text

Status = Literal["ok", "infeasible", "error", "not run"]  # "not run": the batch was interrupted first


@dataclass(frozen=True, eq=False)
class RunResult:
    """The outcome of one job: a summary row, or the error that stopped it."""

    key: str
    run: int
    seed: int
    status: Status
    message: str = ""
    fingerprint: str = ""
    robot: str = ""
    n_dof: int = 0
    alpha: float = float("nan")
    beta: float = float("nan")
    knots: str = ""
    population: int = 0
    generations: int = 0
    T: float = float("nan")
    J: float = float("nan")
    binding: str = ""
    clearance: float = float("nan")  # m, the closest approach to an obstacle over the trajectory (nan: no obstacles)
    self_clearance: float = float("nan")  # m, between the robot's own bodies (nan: self-collision not checked)
    evaluations: int = 0
    wall_time: float = 0.0  # s, in the worker, from receiving the job to its solution (writing excluded)
    reference_source: str = ""
    reference_T: float = float("nan")
    reference_J: float = float("nan")
    warnings: tuple[str, ...] = ()  # warnings raised while solving (e.g. unrealisable inertia), for the client
    attempt: int = 1
    worker: str = ""  # host:pid of the process that solved it
    write_failed: bool = False  # solved, but its folder could not be written (read-only or full output)


SUMMARY_COLUMNS = (
    "task",
    "robot",
    "joints",
    "alpha",
    "beta",
    "knots",
    "population",
    "generations",
    "T",
    "J",
    "binding",
    "clearance",
    "self_clearance",
    "runs",
    "J_best",
    "J_median",
    "J_worst",
    "J_spread_pct",
    "evaluations",
    "wall_time",
    "status",
    "reference",
    "T_ref",
    "J_ref",
    "J_ratio",
)


def summary_rows(results: Iterable[RunResult]) -> list[dict[str, object]]:
    """One row per task: its best run's figures, the best/median/worst J over its runs, and the reference.

    ``J_spread_pct`` is (median − best) / best in per cent, the reproducibility figure of the README.
    Without a published J, a minimum-time task (α = 1) compares its T, since then J = T (Bendali 2012, eq. 3.14).
    """
    by_task: dict[str, list[RunResult]] = {}
    for r in results:
        by_task.setdefault(r.key, []).append(r)
    rows = []
    for key, runs in by_task.items():
        ok = [r for r in runs if r.status == "ok"]
        failed = [r for r in runs if r.status != "ok"]
        status = "ok" if not failed else f"{failed[0].status}: {failed[0].message}"
        if len(failed) > 1:
            status += f" (+{len(failed) - 1} more failed runs)"
        if not ok:
            rows.append({"task": key, "runs": len(runs), "status": status})
            continue
        best = min(ok, key=lambda r: (r.J, r.run))
        values = sorted(r.J for r in ok)
        median = statistics.median(values)
        reference_J = best.reference_J if best.reference_J == best.reference_J else None
        if reference_J is None and best.alpha == 1.0 and best.reference_T == best.reference_T:
            reference_J = best.reference_T
        rows.append(
            {
                "task": key,
                "robot": best.robot,
                "joints": best.n_dof,
                "alpha": best.alpha,
                "beta": best.beta,
                "knots": best.knots,
                "population": best.population,
                "generations": best.generations,
                "T": best.T,
                "J": best.J,
                "binding": best.binding,
                "clearance": _given(best.clearance),
                "self_clearance": _given(best.self_clearance),
                "runs": len(runs),
                "J_best": values[0],
                "J_median": median,
                "J_worst": values[-1],
                "J_spread_pct": 100.0 * (median - values[0]) / values[0],
                "evaluations": best.evaluations,
                "wall_time": statistics.median(r.wall_time for r in ok),
                "status": status,
                "reference": best.reference_source,
                "T_ref": best.reference_T,
                "J_ref": reference_J,
                "J_ratio": best.J / reference_J if reference_J else None,
            }
        )
    return rows


def _given(value: float) -> float | None:
    return None if value != value else value  # nan: not measured, an empty cell


def _cell(value: object) -> str:
    if value is None or (isinstance(value, float) and value != value):
        return ""
    if isinstance(value, float):
        return f"{value:.4g}"
    return str(value)


def summary_csv(rows: Sequence[dict[str, object]]) -> str:
    """The rows as CSV text with a header of SUMMARY_COLUMNS, full precision; an absent value is an empty cell."""
    buffer = io.StringIO()
    writer = csv.DictWriter(buffer, fieldnames=SUMMARY_COLUMNS, lineterminator="\n")
    writer.writeheader()
    for row in rows:
        writer.writerow({k: ("" if row.get(k) is None else row.get(k, "")) for k in SUMMARY_COLUMNS})
    return buffer.getvalue()


def summary_markdown(rows: Sequence[dict[str, object]]) -> str:
    """The rows as a Markdown table, numbers to 4 significant digits; ``|`` and newlines in a cell are escaped."""
    lines = [
        "| " + " | ".join(SUMMARY_COLUMNS) + " |",
        "|" + "---|" * len(SUMMARY_COLUMNS),
        *(
            "| " + " | ".join(_cell(row.get(k)).replace("|", "\\|").replace("\n", " ") for k in SUMMARY_COLUMNS) + " |"
            for row in rows
        ),
    ]
    return "\n".join(lines) + "\n"


TABLE_WIDTH = 100  # characters: the compact table a batch prints at its end fits a 100-column terminal
_TABLE_HEADER = ("task", "T [s]", "J", "J/J_ref", "status")
_TABLE_GAP = "  "
_MIN_STATUS = 24  # characters of the status column kept when names are long ("infeasible: gravity torque…")


def summary_table(rows: Sequence[dict[str, object]], width: int = TABLE_WIDTH) -> str:
    """The rows as a plain-text table of task, T, J, J / J_ref and status, no line longer than ``width``.

    The terminal's view of a batch (the full table is ``summary.md`` / ``summary.csv``): numbers to 4
    significant digits, right-aligned; a task name or a status too long for its column is cut with "…".
    """
    cells = [
        (
            _line(row["task"]),
            _cell(row.get("T")),
            _cell(row.get("J")),
            _cell(row.get("J_ratio")),
            _line(row.get("status", "")),
        )
        for row in rows
    ]
    widths = [max(len(_TABLE_HEADER[k]), *(len(c[k]) for c in cells)) for k in range(len(_TABLE_HEADER))]
    room = width - sum(widths[1:4]) - len(_TABLE_GAP) * (len(_TABLE_HEADER) - 1)
    if widths[0] + widths[4] > room:  # give the status what it needs up to _MIN_STATUS, then the task
        widths[0] = max(len(_TABLE_HEADER[0]), min(widths[0], room - min(widths[4], _MIN_STATUS)))
        widths[4] = max(len(_TABLE_HEADER[4]), room - widths[0])

    def line(values: tuple[str, ...]) -> str:
        task, T, J, ratio, status = values
        parts = (_cut(task, widths[0]).ljust(widths[0]), T.rjust(widths[1]), J.rjust(widths[2]))
        parts += (ratio.rjust(widths[3]), _cut(status, widths[4]))
        return _TABLE_GAP.join(parts).rstrip()

    return "\n".join(line(values) for values in (_TABLE_HEADER, *cells)) + "\n"


def _line(value: object) -> str:
    return " ".join(str(value).split())  # one line: newlines and runs of spaces become one space


def _cut(text: str, width: int) -> str:
    return text if len(text) <= width else text[: max(0, width - 1)] + "…"


def prepare_output(output: Path) -> Path:
    """Create the batch's output folder and check that it takes files, before any solve; return it.

    Raises
    ------
    InputError
        The folder cannot be created or written (a file of that name, read-only, no permission).
    """
    output = Path(output)
    try:
        output.mkdir(parents=True, exist_ok=True)
        fd, probe = tempfile.mkstemp(prefix=".trajplan-probe.", dir=output)
        os.close(fd)
        os.unlink(probe)
    except OSError as err:
        raise InputError(output, "output", "a writable folder", err.strerror or str(err)) from err
    return output


def write_summary(output: Path, results: Iterable[RunResult]) -> tuple[Path, Path]:
    """Write ``summary.csv`` (full precision) and ``summary.md`` (4 digits) into ``output``, each atomically.

    Raises
    ------
    InputError
        A file could not be written (read-only or full output folder); an earlier summary is left as it was.
    """
    rows = summary_rows(results)
    output = Path(output)
    written = []
    for name, text in (("summary.csv", summary_csv(rows)), ("summary.md", summary_markdown(rows))):
        try:
            output.mkdir(parents=True, exist_ok=True)
            written.append(write_text(output / name, text))
        except (OSError, OutputError) as err:  # write_text reports the disk's error as OutputError
            cause = err if isinstance(err, OSError) else err.__cause__
            reason = cause.strerror if isinstance(cause, OSError) and cause.strerror else str(err)
            raise InputError(output / name, "summary", "a writable folder with free space", reason) from err
    return written[0], written[1]
