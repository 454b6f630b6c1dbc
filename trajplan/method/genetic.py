"""A generic real-coded genetic algorithm with feasibility-first ranking (Bendali 2012, §3.3.3; README §5).

`evolve` minimises ``evaluate(genes) -> Fitness`` over a box of real genes. It knows nothing of robots.
One generation:

1. rank the population: feasible before infeasible, feasible by value, infeasible by violation
   (Deb's rules, `rank_order`);
2. choose parents by binary tournament on the rank ("better chromosomes reproduce more");
3. cross each mating with probability ``crossover``: a quarter of the crossed matings by simulated
   binary crossover (SBX), the rest by differential crossover;
4. mutate each gene of each child with probability ``mutation`` by polynomial mutation;
5. evaluate all the children in one call;
6. survival: by default ("plus") the best ``population`` distinct individuals among parents and
   children go on, so the best is never lost; "generational" keeps only the ``elitism`` best parents.

Why these choices. Measured on a 9-gene minimum-time spline profile (two joints with velocity,
acceleration and jerk limits; T of the best after 100 × 200, 10 seeds, seeded with the straight line;
best known T = 1.30758), median [worst]: SBX alone (η = 15) with generational survival and 2 elites,
the textbook real-coded GA, 1.399 [1.409]; differential crossover with plus survival, 1.394 [1.416];
the same with copies of individuals pushed out of the population, 1.30758 [1.30763]; this mix,
1.30762 [1.30768]. On a 12-gene 3-joint case (best known 1.56700) differential crossover alone stalled
at the seed, 1.57079, and the mix gives 1.56708 [1.57079]. A minimum-time criterion is a maximum of
many limits, its optimum at the bottom of narrow oblique ridges: differential steps follow them, while
SBX, gene by gene, refines around good individuals. All randomness comes from the caller's ``rng``:
the same inputs and seed give bit-identical results. Each operator is one vectorised function over
all matings.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from typing import get_args

import numpy as np

from trajplan.terms import Survival

# SBX leaves a gene alone when its two parents differ by less than this (relative to the gene's range,
# or absolute below 1): its spread is proportional to their distance, which is then rounding noise.
_SAME_GENE = 1e-14


@dataclass(frozen=True, eq=False)
class Fitness:
    """The fitness of a population: criterion value and constraint violation of each individual.

    An individual is feasible iff its violation is 0; its value is then the criterion J (to minimise),
    and ``inf`` otherwise. A NaN value or violation ranks as ``inf``.
    """

    value: np.ndarray  # (n_pop,)
    violation: np.ndarray  # (n_pop,) ≥ 0

    @property
    def feasible(self) -> np.ndarray:
        return self.violation == 0.0

    def take(self, indices: np.ndarray) -> Fitness:
        """Return the fitness of the individuals ``indices``, in that order."""
        return Fitness(value=self.value[indices], violation=self.violation[indices])


@dataclass(frozen=True, eq=False)
class GeneticSettings:
    """Settings of `evolve` (Bendali 2012, §3.3.3).

    The settings a task file can give have no default here: their one source is `trajplan.task` (the
    ``DEFAULT_*`` constants a user gets), and a caller passes them all, so the two can never disagree. The
    operators' own parameters, which no task sets, keep their defaults.
    """

    population: int
    generations: int  # at most this many generations after the initial population
    stall_generations: int  # stop after this many generations without a better best
    crossover: float  # probability that a mating is crossed (else the children copy the parents)
    mutation: float  # probability that a gene of a child is mutated
    elitism: int  # best parents copied unchanged into the next generation ("generational" survival)
    survival: Survival  # "plus": the best distinct parents and children survive; "generational": the children
    sbx_share: float = 0.25  # share of crossed matings crossed by SBX, the rest by differential crossover
    differential_weight: float = 0.6  # F of the differential crossover
    differential_rate: float = 0.9  # share of genes a differential child takes from its trial vector
    crossover_eta: float = 15.0  # SBX distribution index: larger keeps children closer to their parents
    mutation_eta: float = 20.0  # polynomial-mutation distribution index: larger makes smaller steps
    # A feasible best that improves by less than this fraction of its value still counts as a stalled
    # generation (it is kept all the same): a converged search stops instead of polishing the last digits.
    stall_tolerance: float = 1e-5
    # Share of the random initial individuals drawn around the seed individuals instead of uniformly in the
    # box (Gaussian steps of 0.2 % to 10 % of each gene's range): a uniform box of 10-20 path genes holds almost
    # no profile better than a good seed, and the search would spend its first generations finding one.
    seed_share: float = 0.5

    def __post_init__(self) -> None:
        # Settings come validated from a task file; these checks guard programming errors only.
        if self.population < 2 or not 0 <= self.elitism < self.population:
            raise ValueError(f"expected population ≥ 2 and 0 ≤ elitism < population, got {self}")
        probabilities = (self.crossover, self.mutation, self.sbx_share, self.differential_rate, self.seed_share)
        if not all(0.0 <= p <= 1.0 for p in probabilities):
            raise ValueError(f"expected probabilities in [0, 1], got {self}")
        if self.generations < 0 or self.stall_generations < 1:
            raise ValueError(f"expected generations ≥ 0 and stall_generations ≥ 1, got {self}")
        if self.survival not in get_args(Survival):
            raise ValueError(f"expected survival in {get_args(Survival)}, got {self.survival!r}")


@dataclass(frozen=True, eq=False)
class GeneticResult:
    """What `evolve` found, and how it got there (one history entry per generation, the initial one first)."""

    best_genes: np.ndarray  # (n_genes,)
    best_value: float  # inf when no individual was ever feasible
    best_violation: float  # 0 when feasible
    history_best: np.ndarray  # (n_gen + 1,) value of the best individual (inf while none is feasible)
    history_mean: np.ndarray  # (n_gen + 1,) mean value of the feasible individuals (nan when none)
    history_feasible: np.ndarray  # (n_gen + 1,) fraction of feasible individuals
    evaluations: int  # individuals evaluated
    generations: int  # generations run after the initial population (n_gen)
    population_genes: np.ndarray  # (n_pop, n_genes) the final population, best first
    population_fitness: Fitness  # its fitness, in the same order


Evaluate = Callable[[np.ndarray], Fitness]
OnGeneration = Callable[[int, float, float, float], None]


def _sort_keys(fitness: Fitness) -> tuple[np.ndarray, np.ndarray]:
    """Return (feasibility class, key within the class): 0 and the value if feasible, 1 and the violation if not."""
    value = np.nan_to_num(np.asarray(fitness.value, dtype=float), nan=np.inf)
    violation = np.nan_to_num(np.asarray(fitness.violation, dtype=float), nan=np.inf)
    feasible = violation == 0.0
    return np.where(feasible, 0, 1), np.where(feasible, value, violation)


def rank_order(fitness: Fitness) -> np.ndarray:
    """Return the indices of the individuals from best to worst by Deb's feasibility rules (README §5).

    A feasible individual beats an infeasible one; between feasible ones the lower value wins, between
    infeasible ones the lower violation. Ties keep index order (the sort is stable).

    Parameters
    ----------
    fitness : Fitness
        Arrays of shape (n_pop,).

    Returns
    -------
    array of int, shape (n_pop,)
    """
    feasibility, key = _sort_keys(fitness)
    return np.lexsort((key, feasibility))  # last key is the primary one; lexsort is stable


def _without_clones(genes: np.ndarray, order: np.ndarray) -> np.ndarray:
    """Move every exact copy of an individual after all distinct ones, keeping ``order`` otherwise.

    Uncrossed, unmutated children are copies of their parents; under plus survival such clones of the
    best would fill the population and end its diversity early.
    """
    _, first = np.unique(genes, axis=0, return_index=True)
    clone = np.ones(genes.shape[0], dtype=bool)
    clone[first] = False
    return order[np.argsort(clone[order], kind="stable")]


def _is_better(candidate: Fitness, incumbent: Fitness) -> bool:
    """Tell whether the single individual ``candidate`` strictly beats ``incumbent`` by Deb's rules."""
    (c_class,), (c_key,) = _sort_keys(candidate)
    (i_class,), (i_key,) = _sort_keys(incumbent)
    return bool(c_class < i_class or (c_class == i_class and c_key < i_key))


def tournament_selection(rank: np.ndarray, n_selected: int, rng: np.random.Generator) -> np.ndarray:
    """Choose ``n_selected`` parents by binary tournament: of two individuals drawn at random, the better ranked wins.

    Parameters
    ----------
    rank : array of int, shape (n_pop,)
        Position of each individual in the ranking (0 for the best).
    n_selected : int
    rng : numpy.random.Generator

    Returns
    -------
    array of int, shape (n_selected,)
        Indices of the winners (with repetition).
    """
    contestants = rng.integers(0, rank.shape[0], size=(n_selected, 2))
    a_wins = rank[contestants[:, 0]] < rank[contestants[:, 1]]
    return np.where(a_wins, contestants[:, 0], contestants[:, 1])


def sbx_crossover(
    parents_a: np.ndarray,
    parents_b: np.ndarray,
    lower: np.ndarray,
    upper: np.ndarray,
    probability: float,
    eta: float,
    rng: np.random.Generator,
) -> tuple[np.ndarray, np.ndarray]:
    """Cross every mating by bounded simulated binary crossover (Deb & Agrawal 1995, bounded form as in pymoo).

    A mating is crossed with ``probability``; in a crossed mating each gene is recombined with
    probability ½ (the rest are inherited unchanged, which keeps good blocks of genes together) and
    the two children's values of a gene are swapped with probability ½. An uncrossed mating yields
    copies of its parents.

    Parameters
    ----------
    parents_a, parents_b : array, shape (n_matings, n_genes)
    lower, upper : array, shape (n_genes,)
        Finite gene bounds; the parents lie within them.
    probability : float
        Crossover probability per mating.
    eta : float
        Distribution index (≥ 0): the larger, the closer the children stay to their parents.
    rng : numpy.random.Generator

    Returns
    -------
    children_a, children_b : array, shape (n_matings, n_genes)
        Within the bounds.
    """
    n_matings, n_genes = parents_a.shape
    # Draw every random number whether it is used or not, so the stream does not depend on the data.
    crossed = rng.random(n_matings) < probability
    recombined = rng.random((n_matings, n_genes)) < 0.5
    u = rng.random((n_matings, n_genes))
    swapped = rng.random((n_matings, n_genes)) < 0.5

    y1 = np.minimum(parents_a, parents_b)
    y2 = np.maximum(parents_a, parents_b)
    span = upper - lower
    distinct = (y2 - y1) > _SAME_GENE * np.maximum(span, 1.0)
    active = crossed[:, None] & recombined & distinct
    delta = np.where(distinct, y2 - y1, 1.0)  # a placeholder where the pair is not recombined

    def spread(distance_to_bound: np.ndarray) -> np.ndarray:
        # β_q of bounded SBX: the spread distribution is truncated so that the child stays in bounds.
        beta = 1.0 + 2.0 * distance_to_bound / delta
        alpha = 2.0 - beta ** -(eta + 1.0)
        inner = u <= 1.0 / alpha
        with np.errstate(divide="ignore", invalid="ignore"):
            low = (u * alpha) ** (1.0 / (eta + 1.0))
            high = (1.0 / (2.0 - u * alpha)) ** (1.0 / (eta + 1.0))
        return np.where(inner, low, high)

    mid = 0.5 * (y1 + y2)
    c1 = mid - 0.5 * spread(np.maximum(y1 - lower, 0.0)) * delta
    c2 = mid + 0.5 * spread(np.maximum(upper - y2, 0.0)) * delta
    c1 = np.clip(c1, lower, upper)
    c2 = np.clip(c2, lower, upper)
    first = np.where(swapped, c2, c1)
    second = np.where(swapped, c1, c2)
    return np.where(active, first, parents_a), np.where(active, second, parents_b)


def differential_crossover(
    parents_a: np.ndarray,
    parents_b: np.ndarray,
    population: np.ndarray,
    lower: np.ndarray,
    upper: np.ndarray,
    probability: float,
    weight: float,
    rate: float,
    rng: np.random.Generator,
) -> tuple[np.ndarray, np.ndarray]:
    """Cross every mating by differential crossover, after differential evolution (Storn & Price 1997).

    A mating is crossed with ``probability``. Its first child is built from the trial vector
    ``a + F (b − a) + F (x_r1 − x_r2)``, its second from ``b + F (a − b) + F (x_r3 − x_r4)``, where
    ``x_r`` are random members of the population and ``F = weight``; each child takes a gene from
    its trial vector with probability ``rate`` (and at least one), the others from its own parent.
    The difference of two population members scales the step to the population's spread and aligns
    it with the valleys the population lies in, so unlike SBX (which works gene by gene) it follows
    narrow oblique ridges, such as those of a minimum-time criterion. An uncrossed mating yields
    copies of its parents.

    Parameters
    ----------
    parents_a, parents_b : array, shape (n_matings, n_genes)
    population : array, shape (n_pop, n_genes)
        Where the difference vectors are drawn from.
    lower, upper : array, shape (n_genes,)
        Gene bounds; children are clipped to them.
    probability : float
        Crossover probability per mating.
    weight : float
        F, the scale of both differences.
    rate : float
        Probability that a child's gene comes from its trial vector.
    rng : numpy.random.Generator

    Returns
    -------
    children_a, children_b : array, shape (n_matings, n_genes)
    """
    n_matings, n_genes = parents_a.shape
    crossed = (rng.random(n_matings) < probability)[:, None]
    donors = rng.integers(0, population.shape[0], size=(4, n_matings))
    taken = rng.random((2, n_matings, n_genes)) < rate
    # At least one gene from the trial vector, so that a crossed child differs from its parent.
    forced = rng.integers(0, n_genes, size=(2, n_matings))
    taken[0, np.arange(n_matings), forced[0]] = True
    taken[1, np.arange(n_matings), forced[1]] = True
    trial_a = parents_a + weight * (parents_b - parents_a) + weight * (population[donors[0]] - population[donors[1]])
    trial_b = parents_b + weight * (parents_a - parents_b) + weight * (population[donors[2]] - population[donors[3]])
    children_a = np.where(crossed & taken[0], np.clip(trial_a, lower, upper), parents_a)
    children_b = np.where(crossed & taken[1], np.clip(trial_b, lower, upper), parents_b)
    return children_a, children_b


def polynomial_mutation(
    genes: np.ndarray,
    lower: np.ndarray,
    upper: np.ndarray,
    probability: float,
    eta: float,
    rng: np.random.Generator,
) -> np.ndarray:
    """Mutate each gene with ``probability`` by bounded polynomial mutation (Deb & Goyal 1996, as in pymoo).

    The step is scaled to the gene's range and its distribution truncated at the bounds, so a mutated
    gene stays within them; most steps are small (about range/η) and a few large.

    Parameters
    ----------
    genes : array, shape (n, n_genes)
        Within the bounds.
    lower, upper : array, shape (n_genes,)
        Finite gene bounds.
    probability : float
        Mutation probability per gene.
    eta : float
        Distribution index (≥ 0): the larger, the smaller the steps.
    rng : numpy.random.Generator

    Returns
    -------
    array, shape (n, n_genes)
    """
    mutated = rng.random(genes.shape) < probability
    u = rng.random(genes.shape)
    span = upper - lower
    safe_span = np.where(span > 0.0, span, 1.0)
    delta1 = (genes - lower) / safe_span
    delta2 = (upper - genes) / safe_span
    power = 1.0 / (eta + 1.0)
    down = u < 0.5
    value_down = 2.0 * u + (1.0 - 2.0 * u) * (1.0 - delta1) ** (eta + 1.0)
    value_up = 2.0 * (1.0 - u) + 2.0 * (u - 0.5) * (1.0 - delta2) ** (eta + 1.0)
    step = np.where(down, value_down**power - 1.0, 1.0 - value_up**power)
    moved = np.clip(genes + step * span, lower, upper)
    return np.where(mutated, moved, genes)


def _offspring(
    genes: np.ndarray,
    rank: np.ndarray,
    n_children: int,
    lower: np.ndarray,
    upper: np.ndarray,
    settings: GeneticSettings,
    rng: np.random.Generator,
) -> np.ndarray:
    """Breed ``n_children`` children: tournament selection, SBX or differential crossover, polynomial mutation."""
    n_matings = (n_children + 1) // 2
    parents = tournament_selection(rank, 2 * n_matings, rng)
    parents_a, parents_b = genes[parents[:n_matings]], genes[parents[n_matings:]]
    # Both operators run over all matings, then one is picked per mating: no loop over matings, and
    # the random stream does not depend on the choice.
    diff_a, diff_b = differential_crossover(
        parents_a,
        parents_b,
        genes,
        lower,
        upper,
        settings.crossover,
        settings.differential_weight,
        settings.differential_rate,
        rng,
    )
    sbx_a, sbx_b = sbx_crossover(parents_a, parents_b, lower, upper, settings.crossover, settings.crossover_eta, rng)
    use_sbx = (rng.random(n_matings) < settings.sbx_share)[:, None]
    children_a, children_b = np.where(use_sbx, sbx_a, diff_a), np.where(use_sbx, sbx_b, diff_b)
    children = np.concatenate([children_a, children_b])[:n_children]
    return polynomial_mutation(children, lower, upper, settings.mutation, settings.mutation_eta, rng)


def _around_seeds(
    random: np.ndarray, seeds: np.ndarray, lower: np.ndarray, upper: np.ndarray, share: float, rng: np.random.Generator
) -> np.ndarray:
    """Replace the first ``share`` of the rows of ``random`` by seeds plus Gaussian steps, clipped to the box.

    Each new individual takes a seed in turn and a step of scale σ·(upper − lower), σ log-uniform in
    [0.002, 0.1], so the initial population spans from close neighbours of the seeds to far ones.
    """
    n_around = int(round(share * random.shape[0]))
    if n_around == 0 or seeds.shape[0] == 0:
        return random
    base = seeds[np.arange(n_around) % seeds.shape[0]]
    sigma = np.exp(rng.uniform(np.log(0.002), np.log(0.1), size=(n_around, 1)))
    around = np.clip(base + sigma * (upper - lower) * rng.standard_normal(base.shape), lower, upper)
    return np.concatenate([around, random[n_around:]])


def _summary(fitness: Fitness, best: Fitness) -> tuple[float, float, float]:
    """Return (best value, mean feasible value or nan, feasible fraction) of a population."""
    feasible = fitness.feasible
    mean = float(np.mean(fitness.value[feasible])) if feasible.any() else float("nan")
    best_value = float(best.value[0]) if best.feasible[0] else float("inf")
    return best_value, mean, float(np.mean(feasible))


def evolve(
    evaluate: Evaluate,
    lower: np.ndarray,
    upper: np.ndarray,
    settings: GeneticSettings,
    rng: np.random.Generator,
    initial: np.ndarray | None = None,
    on_generation: OnGeneration | None = None,
) -> GeneticResult:
    """Minimise ``evaluate`` over the box ``[lower, upper]`` with a real-coded GA (Bendali 2012, §3.3.3; README §5).

    Parameters
    ----------
    evaluate : callable
        ``evaluate(genes)`` with genes of shape (n, n_genes) returns the `Fitness` of those n
        individuals. It is called once for the initial population and once per generation.
    lower, upper : array, shape (n_genes,)
        Finite gene bounds, ``lower ≤ upper``.
    settings : GeneticSettings
    rng : numpy.random.Generator
        The only source of randomness.
    initial : array, shape (n_seeds, n_genes), optional
        Seed individuals: they replace the first rows of the random initial population (clipped to
        the bounds; rows beyond the population size are ignored).
    on_generation : callable, optional
        Called as ``on_generation(generation, best_value, mean_value, feasible_fraction)`` after the
        initial population (generation 0) and after every generation, e.g. for a progress bar.
        ``best_value`` is inf while no individual is feasible; ``mean_value`` is the mean value of the
        feasible individuals (nan when none).

    Returns
    -------
    GeneticResult
        The best individual ever evaluated; with ``elitism ≥ 1`` it is also the first row of the
        final population.

    Notes
    -----
    The run stops after ``settings.generations`` generations, or earlier once the best individual
    has not strictly improved (by `rank_order`'s rules) for ``settings.stall_generations`` generations.
    """
    lower = np.asarray(lower, dtype=float)
    upper = np.asarray(upper, dtype=float)
    if not (np.all(np.isfinite(lower)) and np.all(np.isfinite(upper)) and np.all(lower <= upper)):
        raise ValueError("expected finite gene bounds with lower ≤ upper")
    n_pop, n_genes = settings.population, lower.shape[0]

    genes = lower + rng.random((n_pop, n_genes)) * (upper - lower)
    if initial is not None:
        seeds = np.clip(np.asarray(initial, dtype=float).reshape(-1, n_genes)[:n_pop], lower, upper)
        genes[: seeds.shape[0]] = seeds
        genes[seeds.shape[0] :] = _around_seeds(genes[seeds.shape[0] :], seeds, lower, upper, settings.seed_share, rng)
    fitness = evaluate(genes)
    evaluations = n_pop

    order = rank_order(fitness)
    genes, fitness = genes[order], fitness.take(order)
    best, best_genes = fitness.take(np.array([0])), genes[0].copy()
    history = [_summary(fitness, best)]
    if on_generation is not None:
        on_generation(0, *history[-1])

    # The population is kept sorted best first, so the rank of row p is p.
    rank = np.arange(n_pop)
    plus = settings.survival == "plus"
    n_children = n_pop if plus else n_pop - settings.elitism
    n_kept = n_pop if plus else settings.elitism
    stall = 0
    generation = 0
    while generation < settings.generations and stall < settings.stall_generations:
        generation += 1
        children = _offspring(genes, rank, n_children, lower, upper, settings, rng)
        children_fitness = evaluate(children)
        evaluations += n_children
        # Kept parents (all of them for plus survival, the elites otherwise) compete with the
        # children with the fitness they already have: they are not evaluated again. Parents come
        # first, so a child that ties with a parent ranks after it (the sort is stable).
        genes = np.concatenate([genes[:n_kept], children])
        fitness = Fitness(
            value=np.concatenate([fitness.value[:n_kept], children_fitness.value]),
            violation=np.concatenate([fitness.violation[:n_kept], children_fitness.violation]),
        )
        order = _without_clones(genes, rank_order(fitness))[:n_pop]
        genes, fitness = genes[order], fitness.take(order)
        candidate = fitness.take(np.array([0]))
        if _is_better(candidate, best):
            margin = settings.stall_tolerance * abs(best.value[0])
            significant = not (best.feasible[0] and candidate.value[0] > best.value[0] - margin)
            best, best_genes = candidate, genes[0].copy()
            stall = 0 if significant else stall + 1
        else:
            stall += 1
        history.append(_summary(fitness, best))
        if on_generation is not None:
            on_generation(generation, *history[-1])

    history_best, history_mean, history_feasible = (np.array(column) for column in zip(*history))
    return GeneticResult(
        best_genes=best_genes,
        best_value=float(best.value[0]) if best.feasible[0] else float("inf"),
        best_violation=float(best.violation[0]),
        history_best=history_best,
        history_mean=history_mean,
        history_feasible=history_feasible,
        evaluations=evaluations,
        generations=generation,
        population_genes=genes,
        population_fitness=fitness,
    )
