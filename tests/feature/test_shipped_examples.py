"""Every task under tasks/examples/ solves at its default seed to the numbers the README quotes, to the digits it
quotes them, and the pick-and-place, whose straight path runs through a post, at every seed 0-9 (issue: a README
example that failed at its default seed on some machines).

The quoted numbers are read from the README itself, so that the docs and this test cannot drift apart.
"""

from __future__ import annotations

import re
from pathlib import Path

import pytest

import trajplan

ROOT = Path(__file__).resolve().parents[2]
EXAMPLES = ROOT / "tasks" / "examples"
README = (ROOT / "README.md").read_text(encoding="utf-8")


def _quoted(name: str) -> str:
    """The README's sentence that quotes `trajplan solve tasks/examples/<name>`'s result."""
    flat = " ".join(README.split())
    match = re.search(rf"`trajplan solve tasks/examples/{re.escape(name)}`[^.]*?(T = [^;(]+)", flat)
    assert match, f"the README quotes no result for {name}"
    return flat[match.start() : match.start() + 400]


def _number(text: str, label: str) -> tuple[float, int]:
    """The value after ``label`` in ``text`` and its number of decimals."""
    match = re.search(re.escape(label) + r"\s*(?:[TJ] =\s*)?([0-9]+\.([0-9]+))", text)  # "T = J = 3.214 s" too
    assert match, (label, text)
    return float(match.group(1)), len(match.group(2))


def _agrees(value: float, quoted: tuple[float, int]) -> bool:
    number, decimals = quoted
    return round(value, decimals) == pytest.approx(number, abs=10.0 ** (-decimals - 6))


def test_every_example_task_is_quoted_in_the_readme() -> None:
    for task in sorted(EXAMPLES.glob("*.toml")):
        _quoted(task.name)


@pytest.mark.slow
@pytest.mark.parametrize("name", sorted(p.name for p in EXAMPLES.glob("*.toml")))
def test_an_example_solves_to_the_numbers_the_readme_quotes(name: str) -> None:
    text = _quoted(name)
    solution = trajplan.solve(EXAMPLES / name)
    assert trajplan.verify(solution).ok
    assert _agrees(solution.T, _number(text, "T ="))
    assert _agrees(solution.J, _number(text, "J ="))
    if solution.clearance is not None:
        assert _agrees(solution.clearance.distance, _number(text, "closest approach"))
    if solution.via_xi.size:
        times = [
            float(x) for x in re.findall(r"([0-9]+\.[0-9]+) s", text.split("passed at", 1)[1])[: solution.via_xi.size]
        ]
        decimals = len(str(times[0]).split(".")[1])
        assert [round(float(x) * solution.T, 3) for x in solution.via_xi] == pytest.approx(times, abs=10.0**-decimals)


@pytest.mark.slow
@pytest.mark.parametrize("seed", range(10))
def test_the_pick_and_place_reaches_the_quoted_optimum_at_every_seed(seed: int) -> None:
    quoted = _number(_quoted("planar3r-pick-place.toml"), "T =")
    solution = trajplan.solve(EXAMPLES / "planar3r-pick-place.toml", seed=seed)
    assert trajplan.verify(solution).ok
    assert _agrees(solution.T, quoted)
