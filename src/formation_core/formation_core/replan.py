"""Re-planning the follower law when agents are lost (section 4.2's closing remark).

The paper says any UAV can be promoted to leader when a leader is destroyed. When agents crash
or fall silent, the survivors' formation needs (a) a stress matrix of the surviving graph
(Lemma 2) and (b) leaders that still affinely span R^d (Lemma 3). This module computes both:

1. the stress matrix of the survivors' subgraph; if that graph lost universal rigidity, the
   former neighbours of each lost agent are joined pairwise (the agents can hear each other —
   assumption 3 — so the communication graph is the planner's to choose) and, as a last resort,
   the survivors' complete graph is used;
2. the surviving leaders, topped up with the followers that give the best-conditioned
   Omega_ff (deterministic: ties go to the lowest index) until they affinely span R^d.

The result is an N x N stress with zero rows and columns for the lost agents, so agent indices
never change during a flight.

Equations and lemmas are those of the seed paper, "Affine Formation Maneuver Control for
Multi-Agent Based on Optimal Flight System" (Appl. Sci. 2024, 14(6), 2292,
DOI 10.3390/app14062292).
"""

from __future__ import annotations

from collections import OrderedDict
from collections.abc import Sequence
from dataclasses import dataclass
from itertools import combinations

import numpy as np

from formation_core.affine import check_formation, stress_matrix
from formation_core.errors import InfeasibleFormation


@dataclass(frozen=True)
class Replan:
    """A re-planned formation over the survivors.

    Attributes:
        stress: (N, N) stress matrix, zero rows/columns for lost agents.
        leaders: 0-based leaders among the survivors (ascending).
        promoted: followers that became leaders.
        edges: the survivors' graph actually used (0-based, global indices).
        alive: (N,) survivors.
    """

    stress: np.ndarray
    leaders: list[int]
    promoted: list[int]
    edges: list[tuple[int, int]]
    alive: np.ndarray


def _sub_stress(nominal: np.ndarray, edges: Sequence[tuple[int, int]], keep: np.ndarray) -> np.ndarray:
    row = {int(g): k for k, g in enumerate(keep)}
    local = [(row[i], row[j]) for i, j in edges]
    return stress_matrix(nominal[keep], local)


def _survivor_graphs(edges: Sequence[tuple[int, int]], alive: np.ndarray, n: int) -> list[list[tuple[int, int]]]:
    """Candidate graphs over the survivors, from the least to the most changed."""
    kept = [(i, j) for i, j in edges if alive[i] and alive[j]]
    healed = set(kept)
    for lost in np.flatnonzero(~alive):
        nbrs = sorted({j for i, j in edges if i == lost and alive[j]} | {i for i, j in edges if j == lost and alive[i]})
        healed.update(combinations(nbrs, 2))
    survivors = np.flatnonzero(alive).tolist()
    complete = list(combinations(survivors, 2))
    return [kept, sorted(healed), complete]


def _condition(stress: np.ndarray, leaders: Sequence[int], survivors: Sequence[int]) -> float:
    followers = [i for i in survivors if i not in set(leaders)]
    if not followers:
        return 1.0
    block = stress[np.ix_(followers, followers)]
    return float(np.linalg.cond(block))


_CACHE: OrderedDict[tuple, Replan | InfeasibleFormation] = OrderedDict()
CACHE_SIZE = 256
"""Re-plans kept per process (least recently used dropped): a sweep over seeds loses the same
agents again and again, and each re-plan solves SDPs (about 0.1 s each)."""


def _copy(plan: Replan) -> Replan:
    return Replan(
        stress=plan.stress.copy(),
        leaders=list(plan.leaders),
        promoted=list(plan.promoted),
        edges=list(plan.edges),
        alive=plan.alive.copy(),
    )


def replan(nominal: np.ndarray, edges: Sequence[tuple[int, int]], leaders: Sequence[int], alive: np.ndarray) -> Replan:
    """Stress matrix and leaders for the agents in ``alive`` (see the module docstring).

    A pure function of its arguments, memoised (:data:`CACHE_SIZE` entries per process; every
    call gets its own copy of the arrays).

    Raises:
        InfeasibleFormation: fewer than d + 1 survivors, or no survivors' graph admits a stress
            of rank n_alive - d - 1 (the condition is named).
    """
    nominal = np.asarray(nominal, dtype=float)
    alive = np.asarray(alive, dtype=bool)
    key = (
        nominal.shape,
        nominal.tobytes(),
        tuple((int(i), int(j)) for i, j in edges),
        tuple(int(i) for i in leaders),
        alive.tobytes(),
    )
    hit = _CACHE.get(key)
    if hit is None:
        try:
            hit = _replan(nominal, edges, leaders, alive)
        except InfeasibleFormation as exc:
            hit = exc
        _CACHE[key] = hit
        while len(_CACHE) > CACHE_SIZE:
            _CACHE.popitem(last=False)
    else:
        _CACHE.move_to_end(key)
    if isinstance(hit, InfeasibleFormation):
        raise InfeasibleFormation(hit.condition, str(hit).split(": ", 1)[1])
    return _copy(hit)


def _replan(nominal: np.ndarray, edges: Sequence[tuple[int, int]], leaders: Sequence[int], alive: np.ndarray) -> Replan:
    n, d = nominal.shape
    survivors = np.flatnonzero(alive)
    if survivors.size < d + 1:
        raise InfeasibleFormation(
            "lemma1", f"only {survivors.size} agents left; an affine formation in R^{d} needs {d + 1}"
        )
    last_error: InfeasibleFormation | None = None
    for graph in _survivor_graphs(edges, alive, n):
        try:
            sub = _sub_stress(nominal, graph, survivors)
        except InfeasibleFormation as exc:
            last_error = exc
            continue
        stress = np.zeros((n, n))
        stress[np.ix_(survivors, survivors)] = sub
        break
    else:
        assert last_error is not None
        raise last_error

    chosen = sorted(int(i) for i in leaders if alive[i])
    promoted: list[int] = []
    while True:
        try:
            check_formation(nominal[survivors], _local(graph, survivors), _local_ids(chosen, survivors), sub)
            break
        except InfeasibleFormation as exc:
            if exc.condition != "lemma3":
                raise
        candidates = [int(i) for i in survivors if int(i) not in chosen]
        if not candidates:
            raise InfeasibleFormation("lemma3", "no survivor left to promote: the leaders cannot span R^d")
        best = min(candidates, key=lambda c: (_promotion_score(nominal, stress, [*chosen, c], survivors), c))
        chosen = sorted([*chosen, best])
        promoted.append(best)
    return Replan(stress=stress, leaders=chosen, promoted=promoted, edges=list(graph), alive=alive.copy())


def _promotion_score(nominal: np.ndarray, stress: np.ndarray, leaders: list[int], survivors: np.ndarray) -> float:
    """Smaller is better: spanning leader sets first, then the best-conditioned Omega_ff."""
    pts = nominal[leaders]
    span = np.linalg.matrix_rank(np.hstack((pts, np.ones((len(leaders), 1)))), tol=1e-9)
    spanning_gap = nominal.shape[1] + 1 - min(span, nominal.shape[1] + 1)
    return spanning_gap * 1e12 + min(_condition(stress, leaders, survivors.tolist()), 1e11)


def _local(graph: Sequence[tuple[int, int]], survivors: np.ndarray) -> list[tuple[int, int]]:
    row = {int(g): k for k, g in enumerate(survivors)}
    return [(row[i], row[j]) for i, j in graph]


def _local_ids(ids: Sequence[int], survivors: np.ndarray) -> list[int]:
    row = {int(g): k for k, g in enumerate(survivors)}
    return [row[i] for i in ids]


class ContingencyPlans:
    """Re-plans computed ahead of the loss, so a lost leader is replaced at once.

    :func:`replan` solves the stress SDP of the survivors (hundreds of milliseconds with
    cvxpy); a planner that waits for the loss to solve it leaves the followers tracking a frozen
    leader meanwhile. This cache solves every single-agent loss of the current plan up front
    (``precompute``) and memoises every re-plan asked for, keyed by the survivors and the
    current leaders, so the answer is exactly :func:`replan`'s.
    """

    def __init__(self, nominal: np.ndarray, edges: Sequence[tuple[int, int]]) -> None:
        self.nominal = np.asarray(nominal, dtype=float)
        self.edges = [(int(i), int(j)) for i, j in edges]
        self._memo: dict[tuple[bytes, tuple[int, ...]], Replan | InfeasibleFormation] = {}

    def replan(self, leaders: Sequence[int], alive: np.ndarray) -> Replan:
        """:func:`replan` for ``leaders`` and ``alive``, from the cache when it was solved before.

        Raises:
            InfeasibleFormation: as :func:`replan` (an infeasible case is cached too).
        """
        alive = np.asarray(alive, dtype=bool)
        key = (alive.tobytes(), tuple(sorted(int(i) for i in leaders)))
        hit = self._memo.get(key)
        if hit is None:
            try:
                hit = replan(self.nominal, self.edges, leaders, alive)
            except InfeasibleFormation as exc:
                hit = exc
            self._memo[key] = hit
        if isinstance(hit, InfeasibleFormation):
            raise hit
        return hit

    def precompute(self, leaders: Sequence[int], alive: np.ndarray) -> int:
        """Solve the loss of each one of the agents in ``alive``; returns how many are feasible."""
        alive = np.asarray(alive, dtype=bool)
        feasible = 0
        for i in np.flatnonzero(alive):
            lost = alive.copy()
            lost[i] = False
            try:
                self.replan(leaders, lost)
                feasible += 1
            except InfeasibleFormation:
                pass
        return feasible
