"""The generic real-coded GA: ranking, operators, determinism, elitism, stopping, convergence."""

from __future__ import annotations

import functools
import itertools

import numpy as np
import pytest

from trajplan.method.genetic import (
    Fitness,
    GeneticSettings,
    differential_crossover,
    evolve,
    polynomial_mutation,
    rank_order,
    sbx_crossover,
    tournament_selection,
)


def _unconstrained(f):
    def evaluate(genes: np.ndarray) -> Fitness:
        return Fitness(value=f(genes), violation=np.zeros(genes.shape[0]))

    return evaluate


def _sphere(genes: np.ndarray, centre: np.ndarray) -> np.ndarray:
    return np.sum((genes - centre) ** 2, axis=1)


def _rosenbrock(genes: np.ndarray) -> np.ndarray:
    return np.sum(100.0 * (genes[:, 1:] - genes[:, :-1] ** 2) ** 2 + (1.0 - genes[:, :-1]) ** 2, axis=1)


# The thesis's GA settings (Bendali 2012, §3.3.3) at the sizes the measured bounds below were found with.
# GeneticSettings gives no defaults for the settings a task file can set: trajplan.task is their one source.
BASE = {
    "population": 100,
    "generations": 200,
    "stall_generations": 50,
    "crossover": 0.65,
    "mutation": 0.04,
    "elitism": 2,
    "survival": "plus",
}


def _settings(**given: object) -> GeneticSettings:
    return GeneticSettings(**{**BASE, **given})


RADIUS = 0.3  # the feasible disc of the constrained problem
TARGET = np.array([2.0, 1.0])  # minimise the squared distance to this point, outside the disc


def _disc_problem(genes: np.ndarray) -> Fitness:
    violation = np.maximum(0.0, np.sum(genes**2, axis=1) - RADIUS**2)
    value = np.where(violation > 0.0, np.inf, np.sum((genes - TARGET) ** 2, axis=1))
    return Fitness(value=value, violation=violation)


def _binomial_tolerance(p: float, n: int) -> float:
    return 5.0 * np.sqrt(p * (1.0 - p) / n)  # 5 σ: a false alarm once in ~3·10⁶ runs


def test_rank_order_matches_pairwise_deb_rules() -> None:
    rng = np.random.default_rng(11)
    n = 60
    feasible = rng.random(n) < 0.5
    # Few distinct values, so that ties occur and the index tie-break is exercised.
    value = np.where(feasible, rng.integers(0, 5, n).astype(float), np.inf)
    violation = np.where(feasible, 0.0, rng.integers(1, 4, n).astype(float))
    order = rank_order(Fitness(value=value, violation=violation))

    def better(p: int, q: int) -> int:  # Deb's rules, written out; ties broken by index
        if feasible[p] != feasible[q]:
            return -1 if feasible[p] else 1
        key_p, key_q = (value[p], value[q]) if feasible[p] else (violation[p], violation[q])
        return -1 if (key_p, p) < (key_q, q) else 1

    expected = sorted(range(n), key=functools.cmp_to_key(better))
    np.testing.assert_array_equal(order, expected)


def test_rank_order_puts_nan_last_among_its_class() -> None:
    fitness = Fitness(value=np.array([np.nan, 1.0, np.inf, 2.0]), violation=np.array([0.0, 0.0, 0.5, 0.0]))
    np.testing.assert_array_equal(rank_order(fitness), [1, 3, 0, 2])


def test_tournament_winner_is_the_better_ranked() -> None:
    rng = np.random.default_rng(5)
    rank = rng.permutation(30)
    winners = tournament_selection(rank, 20_000, rng)
    # Binary tournament: the individual of rank r wins with probability (2(n − r) − 1)/n².
    counts = np.bincount(rank[winners], minlength=30) / 20_000
    expected = (2.0 * (30 - np.arange(30)) - 1.0) / 30**2
    assert np.max(np.abs(counts - expected)) < _binomial_tolerance(expected.max(), 20_000)


def test_mutation_rate_is_per_gene() -> None:
    rng = np.random.default_rng(404)
    lower, upper = np.full(10, -1.0), np.full(10, 1.0)
    genes = rng.uniform(-0.9, 0.9, size=(20_000, 10))
    mutated = polynomial_mutation(genes, lower, upper, 0.04, 20.0, rng)
    changed = mutated != genes
    assert abs(changed.mean() - 0.04) < _binomial_tolerance(0.04, changed.size)
    assert np.all(mutated >= lower) and np.all(mutated <= upper)


def test_polynomial_mutation_stays_in_bounds_at_the_bounds() -> None:
    rng = np.random.default_rng(9)
    lower, upper = np.array([0.0, -2.0]), np.array([1.0, 3.0])
    genes = np.tile(np.array([[0.0, 3.0], [1.0, -2.0]]), (500, 1))
    mutated = polynomial_mutation(genes, lower, upper, 1.0, 20.0, rng)
    assert np.all(mutated >= lower) and np.all(mutated <= upper)


@pytest.mark.parametrize("operator", ["sbx", "differential"])
def test_crossover_rate_is_per_mating(operator: str) -> None:
    rng = np.random.default_rng(65)
    n_matings, n_genes = 20_000, 40
    lower, upper = np.zeros(n_genes), np.ones(n_genes)
    parents_a, parents_b = rng.uniform(0.1, 0.9, size=(2, n_matings, n_genes))
    if operator == "sbx":
        children_a, children_b = sbx_crossover(parents_a, parents_b, lower, upper, 0.65, 15.0, rng)
    else:
        population = rng.uniform(0.1, 0.9, size=(50, n_genes))
        children_a, children_b = differential_crossover(
            parents_a, parents_b, population, lower, upper, 0.65, 0.6, 0.9, rng
        )
    # A crossed mating changes at least one gene (SBX recombines each gene with probability ½: all
    # 40 untouched happens with probability 2⁻⁴⁰); an uncrossed one yields copies.
    crossed = np.any(children_a != parents_a, axis=1) | np.any(children_b != parents_b, axis=1)
    assert abs(crossed.mean() - 0.65) < _binomial_tolerance(0.65, n_matings)
    np.testing.assert_array_equal(children_a[~crossed], parents_a[~crossed])
    for children in (children_a, children_b):
        assert np.all(children >= lower) and np.all(children <= upper)


def test_differential_child_is_a_plus_weighted_differences() -> None:
    rng = np.random.default_rng(17)
    population = rng.normal(size=(6, 3))
    parents_a, parents_b = rng.normal(size=(2, 50, 3))
    big = np.full(3, 1e9)  # no clipping
    children_a, _ = differential_crossover(parents_a, parents_b, population, -big, big, 1.0, 0.6, 1.0, rng)
    # Brute force over every donor pair: the child is a + F(b − a) + F(x_r1 − x_r2) for one of them.
    pairs = np.array([population[r1] - population[r2] for r1, r2 in itertools.product(range(6), repeat=2)])
    base = parents_a + 0.6 * (parents_b - parents_a)
    gaps = np.abs(children_a[:, None, :] - (base[:, None, :] + 0.6 * pairs[None])).max(axis=2).min(axis=1)
    # Same arithmetic, maybe in another order: a few ulps of values of order 1.
    assert gaps.max() < 1e-14


def test_same_seed_same_result_other_seed_other_result() -> None:
    evaluate = _unconstrained(functools.partial(_sphere, centre=np.linspace(-1.0, 1.0, 6)))
    lower, upper = np.full(6, -3.0), np.full(6, 3.0)
    settings = _settings(population=30, generations=40)
    one, two = (evolve(evaluate, lower, upper, settings, np.random.default_rng(2012)) for _ in range(2))
    other = evolve(evaluate, lower, upper, settings, np.random.default_rng(2013))
    for field in ("best_genes", "history_best", "history_mean", "population_genes"):
        np.testing.assert_array_equal(getattr(one, field), getattr(two, field))
    assert one.best_value == two.best_value and one.evaluations == two.evaluations
    assert not np.array_equal(one.population_genes, other.population_genes)
    assert one.best_value != other.best_value


@pytest.mark.parametrize("survival", ["plus", "generational"])
def test_best_never_gets_worse_and_one_call_per_generation(survival: str) -> None:
    calls = []

    def evaluate(genes: np.ndarray) -> Fitness:
        calls.append(genes.shape[0])
        return Fitness(value=_rosenbrock(genes), violation=np.zeros(genes.shape[0]))

    settings = _settings(population=20, generations=30, stall_generations=30, survival=survival, elitism=1)
    result = evolve(evaluate, np.full(3, -2.0), np.full(3, 2.0), settings, np.random.default_rng(8))
    assert np.all(np.diff(result.history_best) <= 0.0)
    n_children = 20 if survival == "plus" else 19
    assert calls == [20] + [n_children] * 30
    assert result.evaluations == sum(calls) and result.generations == 30
    assert result.history_best.shape == (31,)
    assert result.best_value == result.history_best[-1] == result.population_fitness.value[0]
    np.testing.assert_array_equal(result.best_genes, result.population_genes[0])
    assert result.best_value == _rosenbrock(result.best_genes[None])[0]


def test_stall_stops_the_run() -> None:
    evaluate = _unconstrained(lambda genes: np.zeros(genes.shape[0]))  # no child can ever be better
    settings = _settings(population=10, generations=100, stall_generations=7)
    result = evolve(evaluate, np.zeros(2), np.ones(2), settings, np.random.default_rng(1))
    assert result.generations == 7
    assert result.evaluations == 10 + 7 * 10
    assert result.history_best.shape == (8,)


def test_improvements_below_the_stall_tolerance_do_not_reset_the_stall_count() -> None:
    # J = 1 + 1e-9·|x|²: every improvement is below 1e-5 of J, so only the stall count can end the run;
    # the best still improves (it is kept), and without a tolerance the run goes on much longer.
    evaluate = _unconstrained(lambda genes: 1.0 + 1e-9 * _sphere(genes, np.zeros(4)))
    base = dict(population=16, generations=300, stall_generations=10)
    lower, upper = np.full(4, -1.0), np.full(4, 1.0)
    tolerant = evolve(evaluate, lower, upper, _settings(**base), np.random.default_rng(3))
    strict = evolve(evaluate, lower, upper, _settings(**base, stall_tolerance=0.0), np.random.default_rng(3))
    assert tolerant.generations == 10
    assert strict.generations > 50
    assert tolerant.best_value <= tolerant.history_best[0]


def test_initial_rows_replace_the_first_random_ones_and_callback_reports() -> None:
    seen = []

    def evaluate(genes: np.ndarray) -> Fitness:
        seen.append(genes.copy())
        return Fitness(value=_sphere(genes, np.zeros(3)), violation=np.zeros(genes.shape[0]))

    seeds = np.array([[0.1, 0.2, 0.3], [5.0, -5.0, 0.0]])  # the second is clipped to the bounds
    reports = []
    settings = _settings(population=12, generations=5, stall_generations=5)
    result = evolve(
        evaluate,
        np.full(3, -1.0),
        np.full(3, 1.0),
        settings,
        np.random.default_rng(4),
        seeds,
        lambda *args: reports.append(args),
    )
    np.testing.assert_array_equal(seen[0][:2], [[0.1, 0.2, 0.3], [1.0, -1.0, 0.0]])
    assert [r[0] for r in reports] == list(range(6))
    np.testing.assert_array_equal([r[1] for r in reports], result.history_best)
    np.testing.assert_array_equal([r[2] for r in reports], result.history_mean)
    np.testing.assert_array_equal([r[3] for r in reports], result.history_feasible)
    # The mean of generation 0 is that of the whole initial population (all feasible here).
    assert reports[0][2] == pytest.approx(np.mean(_sphere(seen[0], np.zeros(3))), rel=1e-15)


def test_shifted_sphere_in_10_dimensions() -> None:
    centre = np.linspace(-2.0, 3.0, 10)
    evaluate = _unconstrained(functools.partial(_sphere, centre=centre))
    result = evolve(evaluate, np.full(10, -5.0), np.full(10, 5.0), _settings(), np.random.default_rng(10))
    # Measured over seeds 0–9 at BASE settings: best values 2e-14 (median) to 9e-14.
    assert result.best_value < 1e-11
    np.testing.assert_allclose(result.best_genes, centre, rtol=0, atol=1e-5)


def test_rosenbrock_in_4_dimensions() -> None:
    evaluate = _unconstrained(_rosenbrock)
    result = evolve(evaluate, np.full(4, -2.0), np.full(4, 2.0), _settings(), np.random.default_rng(0))
    # Measured over seeds 0–5: 0.04 to 0.98 (0.49 for seed 0); the best of the random initial
    # population is ~10. A GA does not solve Rosenbrock's curved valley exactly in 20 000 evaluations.
    assert result.best_value < 1.0


def test_constrained_optimum_on_the_disc_boundary() -> None:
    settings = _settings(population=40, generations=100)
    result = evolve(_disc_problem, np.full(2, -3.0), np.full(2, 3.0), settings, np.random.default_rng(21))
    optimum = RADIUS * TARGET / np.linalg.norm(TARGET)  # the point of the disc nearest TARGET
    best = np.sum((optimum - TARGET) ** 2)
    assert result.best_violation == 0.0
    # Measured over seeds 0–5: value gaps 6e-11 to 3e-7, gene errors up to 6e-5.
    assert 0.0 <= result.best_value - best < 1e-5
    np.testing.assert_allclose(result.best_genes, optimum, rtol=0, atol=1e-3)
    # Once a feasible individual is seen, the best stays feasible.
    first_feasible = int(np.argmax(np.isfinite(result.history_best)))
    assert np.all(np.isfinite(result.history_best[first_feasible:]))
    assert np.all(result.history_feasible[first_feasible:] > 0.0)


def test_never_feasible_reports_the_least_violation() -> None:
    def evaluate(genes: np.ndarray) -> Fitness:
        violation = 1.0 + np.sum(genes**2, axis=1)  # never 0
        return Fitness(value=np.full(genes.shape[0], np.inf), violation=violation)

    settings = _settings(population=20, generations=60, stall_generations=60)
    result = evolve(evaluate, np.full(2, -1.0), np.full(2, 1.0), settings, np.random.default_rng(3))
    assert result.best_value == np.inf
    assert np.all(np.isinf(result.history_best)) and np.all(np.isnan(result.history_mean))
    np.testing.assert_array_equal(result.history_feasible, 0.0)
    # Minimising the violation drives the genes to the origin (violation 1).
    assert result.best_violation - 1.0 < 1e-6


def test_half_the_initial_population_is_drawn_around_the_seeds() -> None:
    seen = []

    def evaluate(genes: np.ndarray) -> Fitness:
        seen.append(genes.copy())
        return Fitness(value=_sphere(genes, np.zeros(6)), violation=np.zeros(genes.shape[0]))

    lower, upper = np.full(6, -10.0), np.full(6, 10.0)
    seed = np.full((1, 6), 3.0)
    settings = _settings(population=41, generations=0)
    evolve(evaluate, lower, upper, settings, np.random.default_rng(8), initial=seed)
    initial = seen[0]
    np.testing.assert_array_equal(initial[0], seed[0])
    distance = np.max(np.abs(initial[1:] - seed[0]) / (upper - lower), axis=1)
    # 20 of the 40 others are within a few σ ≤ 0.3 of the seed; uniform ones are spread over the box
    near = distance[:20]
    assert np.all(near < 5 * 0.3) and np.median(near) < 0.3
    assert np.median(distance[20:]) > 0.3
    none = evolve(
        evaluate,
        lower,
        upper,
        _settings(population=41, generations=0, seed_share=0.0),
        np.random.default_rng(8),
        initial=seed,
    )
    assert none.evaluations == 41


def test_settings_a_task_gives_are_required_and_checked() -> None:
    with pytest.raises(TypeError, match="missing 7 required"):
        GeneticSettings()  # type: ignore[call-arg]
    for bad in ({"survival": "elitist"}, {"elitism": 100}, {"mutation": 1.5}, {"stall_generations": 0}):
        with pytest.raises(ValueError, match="expected"):
            _settings(**bad)
