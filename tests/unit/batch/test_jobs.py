"""The jobs of a batch (trajplan/batch/jobs.py): what a result's fingerprint is made of, so that ``--resume`` reuses
a result only when nothing it was solved from has changed."""

from __future__ import annotations

from pathlib import Path

from data import DATA, panda_task

from trajplan.batch.jobs import plan_jobs


def test_the_fingerprint_follows_the_limits_file(tmp_path: Path) -> None:
    tasks = tmp_path / "tasks"
    tasks.mkdir()
    limits = tasks / "limits.yaml"
    limits.write_text((DATA / "panda_joint_limits.yaml").read_text())
    path = panda_task(tasks, "", "panda.toml")
    path.write_text('limits_file = "limits.yaml"\n' + path.read_text())
    (first,) = plan_jobs(tasks, tmp_path / "out")
    (same,) = plan_jobs(tasks, tmp_path / "out")
    limits.write_text(limits.read_text().replace("max_velocity: 2.175", "max_velocity: 2.0", 1))
    (changed,) = plan_jobs(tasks, tmp_path / "out")
    assert first.error == "" and first.task is not None and first.fingerprint == same.fingerprint
    assert changed.fingerprint != first.fingerprint  # a result solved with the old limits is not reused
