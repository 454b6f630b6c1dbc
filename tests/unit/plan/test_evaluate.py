"""Evaluating profiles: the binding limit, every limit met with equality within the tolerance, named in order."""

from __future__ import annotations

import numpy as np

from trajplan.method.admissible import LimitUsage
from trajplan.plan import evaluate


def _usage(**given: list[float]) -> LimitUsage:
    kinds = ("position", "velocity", "acceleration", "jerk", "effort")
    return LimitUsage(**{k: np.asarray(given.get(k, [0.0, 0.0])) for k in kinds})


def test_binding_limit_names_every_limit_met_with_equality() -> None:
    names = ("shoulder", "elbow")
    assert evaluate.binding_limit(_usage(velocity=[0.3, 0.99]), names) == "none"
    assert evaluate.binding_limit(_usage(effort=[0.2, 1.0]), names) == "effort of joint 'elbow'"
    tolerance = evaluate.BINDING_TOLERANCE
    usage = _usage(velocity=[1.0 - tolerance, 1.0 - 2 * tolerance], jerk=[0.5, 1.0 + 1e-12], effort=[1.0, 0.0])
    # In the order of LIMIT_KINDS, then joints; within the tolerance of 1 counts, twice the tolerance does not.
    assert evaluate.binding_limit(usage, names) == (
        "velocity of joint 'shoulder', jerk of joint 'elbow', effort of joint 'shoulder'"
    )
