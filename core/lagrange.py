"""The interpolating polynomial through values at equispaced times, as weights.

Iterative coupling (``runner/engine/iterative_coupling.py``) carries the values exchanged with
co-simulation FMUs through a communication step [t_n, t_n+1] on the polynomial of degree
k - 1 through their values at t_n+2-k, ..., t_n, t_n+1 (the last k communication points, the
end being the iterate). In the step's own time s = (t - t_n) / h the nodes are 2 - k, ..., 0,
1 and the value at s is sum_j w_j(s) v_j with the Lagrange basis
w_j(s) = prod_{m != j} (s - m) / (j - m). Its error inside the step is O(h^k) for values
with k bounded derivatives (k = 2: the line from t_n to t_n+1).
"""
from __future__ import annotations


def lagrange_weights(s: float, k: int) -> tuple[float, ...]:
    """The weights of the values at the k nodes 2 - k, ..., 0, 1 (oldest first) at ``s``."""
    nodes = range(2 - k, 2)
    weights = []
    for j in nodes:
        w = 1.0
        for m in nodes:
            if m != j:
                w *= (s - m) / (j - m)
        weights.append(w)
    return tuple(weights)
