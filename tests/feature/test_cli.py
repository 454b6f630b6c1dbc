"""End to end: `trajplan solve / verify / plot / check` through typer's CliRunner and the installed command."""

from __future__ import annotations

import shutil
import subprocess
import sys
from pathlib import Path

import h5py
import numpy as np
import pytest
from data import task_text
from PIL import Image
from typer.testing import CliRunner

from trajplan.cli.app import app
from trajplan.io.result import read_solution
from trajplan.plan.verify import verify_solution
from trajplan.plots.figures import figures
from trajplan.robot.dynamics import inverse_dynamics
from trajplan.robot.model import attach_payload
from trajplan.robot.urdf import load_robot
from trajplan.terms import LIMIT_KINDS

ROOT = Path(__file__).resolve().parents[2]
IBM = ROOT / "robots" / "ibm7535.urdf"
PUMA = ROOT / "robots" / "puma560.urdf"

SMALL_TASK = task_text("ibm-small.toml")  # 20 individuals, 15 generations, 6 kg payload, seed 7

runner = CliRunner()


def _write(tmp_path: Path, text: str, name: str = "task.toml") -> Path:
    path = tmp_path / name
    path.write_text(text)
    return path


@pytest.fixture(scope="module")
def solved(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """One small solve shared by the checks below: the output folder."""
    tmp = tmp_path_factory.mktemp("solve")
    task = _write(tmp, SMALL_TASK)
    out = tmp / "out"
    result = runner.invoke(app, ["solve", str(task), "--output", str(out)])
    assert result.exit_code == 0, result.output
    return out


@pytest.mark.slow  # the module's solve draws its plots (~2 s)
def test_solve_writes_the_layout(solved: Path) -> None:
    with h5py.File(solved / "trajectory.h5") as f:
        n_t = f["t"].shape[0]
        for name in ("q", "qd", "qdd", "qddd", "tau"):
            assert f[name].shape == (n_t, 2)
        assert list(f.attrs["joint_names"]) == list(load_robot(IBM).joint_names)
        assert list(f.attrs["units"]) == ["rad", "rad"]
        assert "robot_sha256" in f.attrs and "task_toml" in f.attrs and "trajplan_version" in f.attrs
        # refine_knots = 9: the refined spline Q(ξ) (9 ordinates per joint) replaced the search's P(λ(ξ))
        assert f["profile"].attrs["kind"] == "spline" and f["profile/ordinates"].shape == (9, 2)
        assert f["optimizer/stages/knots"][()].tolist() == [9]
        assert f["optimizer"].attrs["search_J"] > f["solution"].attrs["J"]
        # the dense grid is ten times the optimizer's: 10·(31 − 1) + 1 samples
        assert n_t == 301 == f["profile/xi"].shape[0]
        for key in ("T", "J", "alpha", "beta", "interval", "binding"):
            assert key in f["solution"].attrs
        for key in ("best", "mean", "feasible"):
            assert f[f"optimizer/{key}"].shape[0] == f["optimizer"].attrs["generations"] + 1
        assert f["optimizer"].attrs["seed"] == 7


@pytest.mark.slow  # the module's solve draws its plots
def test_every_limit_holds_on_the_dense_grid(solved: Path) -> None:
    solution = read_solution(solved / "trajectory.h5")
    traj = solution.trajectory
    # Torques recomputed here from the stored states and the robot (with the task's payload, tip frame at
    # the end of link 2): the same model, so they agree to rounding.
    robot = attach_payload(load_robot(IBM), 6.0, np.zeros(3), np.diag([0.01, 0.01, 0.01]))
    tau = inverse_dynamics(robot, traj.q, traj.qd, traj.qdd)
    np.testing.assert_allclose(tau, traj.tau, rtol=0, atol=1e-9)
    assert np.all(np.abs(tau) <= solution.limits.effort * (1 + 1e-9))
    np.testing.assert_allclose(traj.q[0], [0.0, 0.689], rtol=0, atol=1e-12)
    np.testing.assert_allclose(traj.q[-1], [0.433, -0.689], rtol=0, atol=1e-12)
    np.testing.assert_allclose(traj.qd[[0, -1]], 0.0, rtol=0, atol=1e-12)
    assert traj.t[-1] == pytest.approx(solution.T, rel=1e-15)


@pytest.mark.slow  # the module's solve draws its plots
def test_verify_passes_on_a_fresh_result(solved: Path) -> None:
    result = runner.invoke(app, ["verify", str(solved / "trajectory.h5")])
    assert result.exit_code == 0, result.output
    solution = read_solution(solved / "trajectory.h5")
    check = verify_solution(solution)  # what the command prints, from the library
    assert check.ok and check.problems == ()
    # J recomputed from the torques agrees with the optimizer's to rounding (verify's own tolerance is 1e-9).
    assert pytest.approx(solution.J, rel=1e-9, abs=0) == check.J
    lines = result.output.splitlines()
    header = next(line for line in lines if "limit" in line and "j1" in line)
    assert header.index("j1") < header.index("j2")  # one column per joint, named as in the URDF
    for kind in LIMIT_KINDS:
        row = next(line for line in lines if line.strip("│┃ ").startswith(kind))
        assert [f"{u:.6f}" for u in getattr(check.usage, kind)] == [
            cell.strip() for cell in row.strip("│┃ ").split("│")[1:]
        ], row
    assert f"T = {solution.T:.6g} s, J = {check.J:.6g} (stored {solution.J:.6g})" in result.output
    assert (
        "ok: every limit holds on the dense grid; every stored item agrees with its recomputation or its SHA-256; "
        "every file matches manifest.json" in result.output
    )


@pytest.mark.slow  # the module's solve draws its plots
def test_verify_fails_on_a_tampered_result(solved: Path, tmp_path: Path) -> None:
    tampered = tmp_path / "trajectory.h5"
    shutil.copy(solved / "trajectory.h5", tampered)
    with h5py.File(tampered, "r+") as f:
        f["solution"].attrs["T"] = 0.5 * f["solution"].attrs["T"]  # twice as fast: the torques break
    result = runner.invoke(app, ["verify", str(tampered)])
    assert result.exit_code == 1
    check = verify_solution(read_solution(tampered))
    assert not check.ok and check.broken
    assert any(line.startswith("effort of joint ") for line in check.broken)
    for line in check.problems:  # every problem is reported, naming the file
        assert f"error: {tampered}: {line}" in result.output
    assert "stored J = " in result.output  # J at half the time no longer matches either
    assert "ok:" not in result.output


@pytest.mark.slow  # the module's solve draws its plots
def test_plots_exist_and_hold_the_trajectory(solved: Path) -> None:
    for stem in ("q", "qd", "qdd", "qddd", "tau", "usage", "convergence", "summary"):
        assert (solved / f"{stem}.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    assert not list(solved.glob(".*partial")) and not list(solved.parent.glob(".*partial"))
    solution = read_solution(solved / "trajectory.h5")
    drawn = figures(solution)
    for series in ("q", "qd", "qdd", "qddd", "tau"):
        for i, ax in enumerate(drawn[series].axes):
            x, y = ax.lines[0].get_data()
            np.testing.assert_array_equal(x, solution.trajectory.t)
            np.testing.assert_array_equal(y, getattr(solution.trajectory, series)[:, i])
            assert ax.get_title(loc="left") == solution.joint_names[i]
    # effort limits dashed at ±τmax on the torque panels, or named off scale when far from the torque
    for i, ax in enumerate(drawn["tau"].axes):
        levels = sorted(line.get_ydata()[0] for line in ax.lines[1:] if line.get_linestyle() == "--")  # not T_ref
        effort = solution.limits.effort[i]
        if levels:
            assert levels == pytest.approx([-effort, effort], rel=0, abs=1e-12)
        else:
            assert ax.get_legend().get_texts()[0].get_text() == f"limits ±{effort:.3g} N·m off scale"
    best = drawn["convergence"].axes[0].lines[0].get_ydata()
    np.testing.assert_array_equal(best, solution.history.best)


@pytest.mark.slow  # the module's solve draws its plots, and this redraws them (~2 s)
def test_plot_command_redraws(solved: Path, tmp_path: Path) -> None:
    result = runner.invoke(app, ["plot", str(solved / "trajectory.h5"), "--output", str(tmp_path), "--format", "svg"])
    assert result.exit_code == 0, result.output
    assert (tmp_path / "summary.svg").read_text().lstrip().startswith("<?xml")
    result = runner.invoke(app, ["plot", str(solved / "trajectory.h5"), "-o", str(tmp_path / "png"), "--dpi", "50"])
    assert result.exit_code == 0, result.output
    with Image.open(tmp_path / "png" / "usage.png") as small, Image.open(solved / "usage.png") as default:
        assert small.info["dpi"] == pytest.approx((50, 50), abs=0.05)  # --dpi (PNG stores px per metre)
        assert default.info["dpi"] == pytest.approx((200, 200), abs=0.05)  # solve's default
        assert abs(small.size[0] - default.size[0] / 4) <= 1


def test_check_prints_robot_and_task(tmp_path: Path) -> None:
    result = runner.invoke(app, ["check", str(_write(tmp_path, SMALL_TASK))])
    assert result.exit_code == 0, result.output
    robot = load_robot(IBM)
    rows = {}
    for line in result.output.splitlines():
        cells = [c.strip() for c in line.strip("│┃ ").split("│")]
        if cells[0] in robot.joint_names:
            rows[cells[0]] = cells
    assert list(rows) == ["j1", "j2"]  # robots/ibm7535.urdf's joints, base to tip
    # type, start, goal, lower, upper, velocity, accel., jerk, effort (URDF: 25 and 9 N·m), mass of the body
    assert rows["j1"][1:10] == ["continuous", "0", "0.433", "-inf", "inf", "inf", "inf", "inf", "25"]
    assert rows["j2"][1:10] == ["continuous", "0.689", "-0.689", "-inf", "inf", "inf", "inf", "inf", "9"]
    # body 2 carries the 6 kg payload of the task
    assert rows["j2"][10] == f"{robot.masses[1] + 6.0:.6g}"
    assert "root 'base_link', tip 'tool'" in result.output
    assert "massless links (no <inertial>): tool" in result.output
    assert "task 'ibm-small': alpha = 0.5, beta = 1.0, gravity = [0.0, 0.0, -9.81] m/s²" in result.output
    assert "knots 5/5, population 20, generations 15, samples 31, seed 7; payload 6.0 kg" in result.output
    assert not (tmp_path / "outputs").exists()


def _datasets(path: Path) -> dict[str, np.ndarray]:
    with h5py.File(path) as f:
        return {name: f[name][()] for name in ("t", "q", "qd", "qdd", "qddd", "tau", "profile/ordinates")}


@pytest.mark.slow  # three solves with their plots (~6 s)
def test_same_seed_same_result_other_seed_other_result(tmp_path: Path) -> None:
    task = _write(tmp_path, SMALL_TASK)
    runs = {}
    for label, seed in (("a", 7), ("b", 7), ("c", 8)):
        out = tmp_path / label
        result = runner.invoke(app, ["solve", str(task), "--output", str(out), "--seed", str(seed), "--quiet"])
        assert result.exit_code == 0, result.output
        assert result.output == ""  # --quiet: nothing on the terminal
        runs[label] = _datasets(out / "trajectory.h5")
    for name in runs["a"]:
        np.testing.assert_array_equal(runs["a"][name], runs["b"][name])
    assert not np.array_equal(runs["a"]["profile/ordinates"], runs["c"]["profile/ordinates"])


@pytest.mark.slow  # two subprocesses, a solve with its plots (~5 s)
def test_installed_command_and_python_m(tmp_path: Path) -> None:
    task = _write(tmp_path, SMALL_TASK)
    out = tmp_path / "out"
    trajplan = shutil.which("trajplan")
    assert trajplan is not None, "the trajplan command is not installed (pip install -e .)"
    solve = subprocess.run([trajplan, "solve", str(task), "-o", str(out), "-q"], capture_output=True, text=True)
    assert solve.returncode == 0, solve.stderr
    verify = subprocess.run(
        [sys.executable, "-m", "trajplan", "verify", str(out / "trajectory.h5")], capture_output=True, text=True
    )
    assert verify.returncode == 0, verify.stderr


INFEASIBLE_TASK = f"""
robot = "{PUMA}"

[motion]
start = [0.0, "-pi/6", 0.0, "-pi/3", 0.0, 0.0]
goal = ["2*pi/3", "pi/6", "pi/4", "pi/3", "-pi/4", "pi/6"]

[limits]
effort = [97.6, 5.0, 89.4, 24.2, 20.1, 21.3]  # joint 2 cannot hold the arm up

[optimizer]
population = 10
generations = 3
samples = 21
"""


def test_infeasible_task_exits_3_naming_the_joint(tmp_path: Path) -> None:
    task = _write(tmp_path, INFEASIBLE_TASK)
    result = runner.invoke(app, ["solve", str(task), "--output", str(tmp_path / "out")])
    assert result.exit_code == 3, result.output
    joint = "j2"  # robots/puma560.urdf names its joints j1 … j6
    assert f"gravity torque of joint '{joint}' exceeds its effort limit at the start configuration" in result.output
    assert not (tmp_path / "out").exists()


BAD_INPUTS = [
    # (replace this, with that, the field the message must name)
    ('name = "ibm-small"', 'name = "ibm-small"\ncolour = "red"', "colour"),
    ("start = [0.0, 0.689]", "start = [0.0, 0.689, 0.1]", "motion.start"),
    ("start = [0.0, 0.689]", 'start = [0.0, "2*pie"]', "motion.start[1]"),
    ("start = [0.0, 0.689]", "start = [0.0, \"__import__('os')\"]", "motion.start[1]"),
    (f'robot = "{IBM}"', 'robot = "no/such/robot.urdf"', "robot"),
    ("[objective]", "[objective\n", "line"),
    ("alpha = 0.5", "alpha = 0.5\nbeta = 0.5", "objective.beta"),
    ("seed = 7", "seed = 7\nmutation = -0.1", "optimizer.mutation"),
    ("seed = 7", "seed = 7\ncrossover = 1.5", "optimizer.crossover"),
    ("population = 20", "population = 1", "optimizer.population"),
    ("samples = 31", "samples = 30", "optimizer.samples"),
    ("alpha = 0.5", "alpha = 1.5", "objective.alpha"),
    ("[payload]\nmass = 6.0", "[payload]\nmas = 6.0", "payload"),
    ("[objective]", "[limits]\nvelocity = [1.0, 0.0]\n\n[objective]", "limits.velocity"),
    ("[objective]", '[output]\nformat = "jpg"\n\n[objective]', "output.format"),
    ('name = "ibm-small"', 'name = "ibm-small"\ngravity = [0, 0]', "gravity"),
]


@pytest.mark.parametrize(("old", "new", "field"), BAD_INPUTS)
def test_bad_input_exits_1_naming_file_and_field(tmp_path: Path, old: str, new: str, field: str) -> None:
    assert old in SMALL_TASK
    task = _write(tmp_path, SMALL_TASK.replace(old, new, 1))
    out = tmp_path / "out"
    result = runner.invoke(app, ["solve", str(task), "--output", str(out)])
    assert result.exit_code == 1, result.output
    assert result.output.startswith("error: ")
    assert str(task) in result.output and field in result.output
    assert not out.exists()


def test_start_outside_the_position_limits(tmp_path: Path) -> None:
    text = SMALL_TASK.replace("[objective]", "[limits]\nupper = [0.3, 3.0]\n\n[objective]").replace(
        "goal = [0.433, -0.689]", "goal = [0.2, -0.689]"
    )
    task = _write(tmp_path, text.replace("start = [0.0, 0.689]", "start = [0.5, 0.689]"))
    result = runner.invoke(app, ["solve", str(task), "--output", str(tmp_path / "out")])
    assert result.exit_code == 1
    assert str(task) in result.output and "motion.start[0]" in result.output
    assert not (tmp_path / "out").exists()


def test_missing_task_file(tmp_path: Path) -> None:
    result = runner.invoke(app, ["solve", str(tmp_path / "nope.toml")])
    assert result.exit_code == 1
    assert "nope.toml" in result.output
