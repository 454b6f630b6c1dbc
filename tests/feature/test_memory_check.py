"""Every way to solve applies the same memory check before any work (README, Performance): the command line, the
Python API and a batch worker refuse a task whose estimated peak exceeds the bound, naming the keys to lower."""

from __future__ import annotations

from pathlib import Path

import pytest
from data import task_text

import trajplan
from trajplan.batch.jobs import plan_jobs, run_job
from trajplan.plan.budget import default_memory_bound

# 100,000 individuals × 100,001 samples: an estimate of terabytes, refused on any machine in well under a second
HUGE = "\n[optimizer]\npopulation = 100000\nsamples = 100001\n"


def _task(tmp_path: Path) -> Path:
    text = task_text("ibm-small.toml")
    text = text[: text.index("[optimizer]")] + HUGE.strip() + "\n"
    path = tmp_path / "tasks" / "huge.toml"
    path.parent.mkdir()
    path.write_text(text)
    return path


def test_the_api_and_a_batch_worker_refuse_what_the_command_refuses(tmp_path: Path) -> None:
    assert default_memory_bound() is not None  # the machine's memory is known here (Linux)
    task = _task(tmp_path)
    with pytest.raises(trajplan.TaskError, match=r"huge\.toml: optimizer: expected settings whose solve fits in"):
        trajplan.solve(task)
    (job,) = plan_jobs(task.parent, tmp_path / "out")
    row = run_job(job)
    assert row.status == "error" and "optimizer: expected settings whose solve fits in" in row.message
    assert not (tmp_path / "out" / "huge").exists()
