"""The reports' in-run test of σ (reports/analysis/sigma/repeats.py) as the model sees it before the run.

Per axis the scatter of first-step repeats (and null differences) gives X, χ²_ν when the noise model's
σ is right; the reports reject σ when P(χ²_ν ≥ X) < REJECT_P and then judge every measurement of the
axis again with σ·ρ, ρ = √(X/ν), and k widened to the Student-t quantile for ν. Where σ is right the
test rejects with probability REJECT_P exactly, and given a rejection X is χ²_ν conditioned on its upper
REJECT_P tail: `rejection_nodes` gives that law as a quadrature for the plan's characteristic.
"""

from __future__ import annotations

import functools
import math

from tiltlab.engine.model.statistics.chi2 import chi2_isf

# The upper-tail probability at which the scatter of repeats rejects the σ the run was judged with: 1 %
# (a test per axis and run; a false rejection costs only a wider interval, never a false verdict).
REJECT_P = 0.01

# Points of the midpoint rule over the rejected tail's probability: the integrand (a verdict's probability
# at σ·ρ) is monotone and bounded by 1 in the tail's probability u, so the rule errs by at most
# REJECT_P / NODES in any probability it integrates.
NODES = 64


@functools.lru_cache(maxsize=256)
def rejection_nodes(dof: int, reject_p: float = REJECT_P, nodes: int = NODES) -> tuple[tuple[float, float], ...]:
    """((weight, ρ), …) of X ~ χ²_dof given P(χ²_dof ≥ X) < reject_p, weights summing to reject_p:
    the midpoints u_j = reject_p·(j + ½)/nodes of the tail's probability, X_j its χ² quantile."""
    if dof < 1:
        return ()
    w = reject_p / nodes
    return tuple((w, math.sqrt(chi2_isf(reject_p * (j + 0.5) / nodes, dof) / dof)) for j in range(nodes))
