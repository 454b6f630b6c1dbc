"""Summary rows and tables of a batch, from hand-made results: no process, no solve."""

from __future__ import annotations

import csv
import io
import math
import statistics
from pathlib import Path

import pytest

from trajplan.batch.summary import (
    SUMMARY_COLUMNS,
    TABLE_WIDTH,
    RunResult,
    summary_csv,
    summary_markdown,
    summary_rows,
    summary_table,
)
from trajplan.io.toml_task import load_task


def _ok(key: str, run: int, J: float, **given: object) -> RunResult:
    fields = dict(robot="ibm7535.urdf", n_dof=2, alpha=0.5, beta=1.0, knots="5/5", population=20, generations=9)
    fields |= dict(T=2 * J, binding="none", evaluations=200, wall_time=1.0 + run)
    return RunResult(key=key, run=run, seed=run, status="ok", J=J, **(fields | given))


def test_one_row_per_task_with_best_median_worst_and_spread() -> None:
    runs = [_ok("a", 0, 0.40), _ok("a", 1, 0.35), _ok("a", 2, 0.38), _ok("b", 0, 1.0)]
    rows = summary_rows(runs)
    assert [row["task"] for row in rows] == ["a", "b"]  # first appearance order
    a = rows[0]
    assert (a["J_best"], a["J_median"], a["J_worst"]) == (0.35, 0.38, 0.40)
    assert a["J"] == 0.35 and a["T"] == 0.70  # the best run's own figures
    assert a["J_spread_pct"] == pytest.approx(100 * (0.38 - 0.35) / 0.35, rel=1e-15)
    assert a["wall_time"] == statistics.median([1.0, 2.0, 3.0]) and a["runs"] == 3 and a["status"] == "ok"
    assert rows[1]["J_spread_pct"] == 0.0


def test_ties_go_to_the_first_run() -> None:
    rows = summary_rows([_ok("a", 1, 0.5, T=2.0), _ok("a", 0, 0.5, T=1.0)])
    assert rows[0]["T"] == 1.0


def test_failed_runs_are_reported_and_a_task_without_a_solve_keeps_its_message() -> None:
    runs = [
        _ok("a", 0, 0.4),
        RunResult("a", 1, 1, "infeasible", "gravity torque of joint 'j2' exceeds its effort limit"),
        RunResult("a", 2, 2, "error", "worker lost"),
        RunResult("bad", 0, 0, "error", "bad.toml: objective.alpha: expected a number in [0, 1], got 1.5"),
    ]
    a, bad = summary_rows(runs)
    assert a["status"] == "infeasible: gravity torque of joint 'j2' exceeds its effort limit (+1 more failed runs)"
    assert a["runs"] == 3 and a["J_best"] == a["J_worst"] == 0.4  # the figures of the runs that solved
    assert bad == {"task": "bad", "runs": 1, "status": "error: " + runs[3].message}


def test_reference_ratio_and_the_minimum_time_fallback() -> None:
    published = _ok("a", 0, 0.33, reference_source="Bendali 2012, figure 4.6", reference_T=0.55, reference_J=0.366)
    (row,) = summary_rows([published])
    assert row["J_ref"] == 0.366 and row["J_ratio"] == pytest.approx(0.33 / 0.366, rel=1e-15)
    # α = 1 and only a published T: then J = T (eq. 3.14), so T is the J to compare with
    (row,) = summary_rows([_ok("m", 0, 0.35, alpha=1.0, reference_source="table 4.2", reference_T=0.428)])
    assert row["J_ref"] == 0.428 and row["J_ratio"] == pytest.approx(0.35 / 0.428, rel=1e-15)
    # α < 1 with only a T: nothing to compare J with
    (row,) = summary_rows([_ok("n", 0, 0.35, reference_source="fig", reference_T=0.5)])
    assert row["J_ref"] is None and row["J_ratio"] is None


def test_csv_has_full_precision_and_empty_cells_for_absent_values() -> None:
    rows = summary_rows([_ok("a", 0, 1 / 3), RunResult("b", 0, 0, "error", "boom")])
    table = list(csv.DictReader(io.StringIO(summary_csv(rows))))
    assert list(table[0]) == list(SUMMARY_COLUMNS)
    assert float(table[0]["J"]) == 1 / 3  # repr precision: reads back bit for bit
    assert table[0]["J_ref"] == "" and table[0]["T_ref"] == "nan"  # None is empty; a float nan stays "nan"
    assert table[1]["status"] == "error: boom" and table[1]["J"] == ""


def test_markdown_rounds_to_four_digits_and_escapes_cells() -> None:
    rows = summary_rows([_ok("a", 0, 1 / 3, binding="effort of joint 'j2'"), RunResult("b|c", 0, 0, "error", "x\ny")])
    lines = summary_markdown(rows).splitlines()
    assert lines[0] == "| " + " | ".join(SUMMARY_COLUMNS) + " |"
    assert lines[1] == "|" + "---|" * len(SUMMARY_COLUMNS)
    cells = lines[2].split(" | ")
    assert cells[SUMMARY_COLUMNS.index("J")] == "0.3333"
    assert cells[SUMMARY_COLUMNS.index("binding")] == "effort of joint 'j2'"
    assert lines[3].startswith("| b\\|c |") and "error: x y" in lines[3]  # one table row per task, whatever the text
    assert len(lines) == 4 and not math.isnan(float(cells[SUMMARY_COLUMNS.index("T")]))


def _thesis_results(tasks_dir: Path) -> list[RunResult]:
    """A row per thesis task as a batch would give it, without solving: J a hair off the reference, T = 2 J."""
    results = []
    for path in sorted((tasks_dir / "thesis").glob("*.toml")):
        task = load_task(path)
        ref = task.reference
        J = (ref.J if ref and ref.J else ref.T if ref and ref.T else 1.2345) * 1.0042
        given = dict(
            reference_source=ref.source if ref else "",
            reference_T=ref.T if ref and ref.T else math.nan,
            reference_J=ref.J if ref and ref.J else math.nan,
        )
        results.append(_ok(path.stem, 0, J, T=J * 2, alpha=task.objective.alpha, **given))
    return results


def test_terminal_table_of_the_thesis_fits_100_columns(tasks_dir: Path) -> None:
    results = _thesis_results(tasks_dir)
    # The longest failures the batch gives: an infeasible task, and a bad file's message with its whole path.
    long_path = tasks_dir / "thesis" / ("sub-folder/" * 6) / "ex9-a-task-with-a-long-name.toml"
    results[3] = RunResult(results[3].key, 0, 0, "infeasible", "gravity torque of joint 'j2' exceeds its effort limit")
    results[4] = RunResult(results[4].key, 0, 0, "error", f"{long_path}: objective.alpha: expected a number, got 1.5")
    rows = summary_rows(results)
    lines = summary_table(rows).splitlines()
    assert max(len(line) for line in lines) <= TABLE_WIDTH == 100, "\n".join(lines)
    assert lines[0].split() == ["task", "T", "[s]", "J", "J/J_ref", "status"] and len(lines) == len(rows) + 1
    for line, row in zip(lines[1:], rows, strict=True):
        assert line.startswith(f"{row['task']} ")  # the names fit whole
        if row["status"] == "ok":
            cells = line.split()
            assert cells[1:3] == [f"{row['T']:.4g}", f"{row['J']:.4g}"] and cells[-1] == "ok"
            assert cells[3] == (f"{row['J_ratio']:.4g}" if row["J_ratio"] else "ok")
    # A long status is cut, not wrapped (summary.md keeps it whole), and the line is exactly the width then.
    for line in lines[4:6]:
        assert line.split()[1] in ("infeasible:", "error:") and line.endswith("…") and len(line) == TABLE_WIDTH
    assert lines[4].split(maxsplit=1)[1].startswith("infeasible: gravity torque of joint 'j2'")


def test_terminal_table_columns_line_up_and_cut_what_does_not_fit() -> None:
    rows = summary_rows([_ok("a", 0, 0.5, T=1.0), _ok("a-much-longer-name", 0, 12.5, T=0.125)])
    lines = summary_table(rows).splitlines()
    assert lines == [
        "task                T [s]     J  J/J_ref  status",
        "a                       1   0.5           ok",
        "a-much-longer-name  0.125  12.5           ok",
    ]
    narrow = summary_table(summary_rows([_ok("x" * 80, 0, 0.5, T=1.0)]), width=60).splitlines()
    assert max(map(len, narrow)) <= 60 and narrow[1].startswith("x" * 30) and "…" in narrow[1]


def test_the_best_runs_closest_approaches_are_columns_and_empty_where_none() -> None:
    runs = [
        _ok("cell", 0, 0.40, clearance=0.004, self_clearance=0.031),
        _ok("cell", 1, 0.35, clearance=0.0021, self_clearance=0.027),
        _ok("free", 0, 1.0),
    ]
    cell, free = summary_rows(runs)
    assert (cell["clearance"], cell["self_clearance"]) == (0.0021, 0.027)  # run 1's, the best J
    table = list(csv.DictReader(io.StringIO(summary_csv([cell, free]))))
    assert (table[0]["clearance"], table[0]["self_clearance"]) == ("0.0021", "0.027")
    assert (table[1]["clearance"], table[1]["self_clearance"]) == ("", "")
    assert "| 0.0021 | 0.027 |" in summary_markdown([cell])
