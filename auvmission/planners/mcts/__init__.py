"""InfoMCTS: the paper's MCTS-based informative path planner, with the vehicle's constraints.

One iteration (paper, "MCTS-based Informative Path Planner", algorithm InfoMCTS):

1. **Select.** From the root, descend by UCT,
   ``argmax_c [ Qn_c + C sqrt(ln N_parent / N_c) ]`` with ``C = c_uct`` (sqrt 2), until a node
   that can still be expanded: it has fewer than ``max_children`` (5) children, has not failed
   :data:`MAX_EXPAND_FAILURES` expansions and has budget for one more step. Subtrees with nothing
   left to expand are skipped.

   **Normalisation.** UCT assumes values in [0, 1]. Node values here are sums of Mahalanobis
   distances discounted by ``eta ** depth``, so their scale shrinks with depth. ``normalise =
   "depth"`` (the default) divides a node's value by the running maximum of the values of all
   nodes at the same depth (every value ever computed at that depth, so ``Qn`` stays in [0, 1]
   and siblings, which share a depth, share a scale). ``normalise = "root"`` divides by the
   running maximum discounted return of a whole path (tree prefix plus rollout) seen so far,
   which bounds every node value as well.

2. **Expand (Act).** With probability ``aim_probability`` the action aims at an informative
   location: the argmax of the farthest-first reward ``R_m(z; Z_tree)`` among ``n_aim`` (100)
   locations, ``Z_tree`` being every feature sampled on the tree's legs; else it extends in a
   random direction within the turn the vehicle can make on the step (``max_turn_rad`` of the
   constraints). The candidate locations are
   drawn from a seeded pool of ``aim_pool`` (2 000) state-valid locations with features, drawn once
   per plan, whose rewards are kept current incrementally (each new tree leg lowers the pool's
   min-distance array with one pool x leg-samples distance block), so an aim is a lookup. The
   step is the expansion distance (or the budget left, when shorter, down to
   ``min_step_fraction`` x the expansion); a target that needs a sharper turn than the vehicle
   can make is approached with the largest allowed turn. The preferred heading is followed by
   alternatives at +-15, 30, 45, 60, 90, 120, 150 and 180 degrees from it (those within the turn
   limit); a child's heading must differ from its siblings' by at least
   ``min_sibling_angle_deg`` (20). All candidates are checked at once
   (``Constraints.leg_codes``) with the node's incoming heading; the first valid one is the new
   child. When none is valid the expansion is skipped (paper) and counted as an iteration.

3. **Simulate.** ``n_rollouts`` (4) rollouts from the new node follow the same action policy
   (aiming among ``n_aim_rollout`` (10) pool locations against the tree's features; no sibling
   rule) until the budget is spent or the action hits an obstacle (fails the motion checks), as in
   the paper. ``rollout_retries`` (0) lets a rollout that hits an obstacle try the alternative
   headings of that step instead, that many times. For speed the rollouts are checked together
   and speculatively: each round builds, for every rollout, the candidates of its current step
   and the chain of preferred steps that follows (up to :data:`CHAIN_HORIZON` steps, doubling
   each round: most rollouts on rough terrain stop early), checks every leg of every rollout in one
   vectorised call (the first round also carries the expansion's candidates, betting that the
   preferred one is valid) and accepts each chain up to its first failure. The outcome equals
   stepping one leg at a time with the same random draws.

4. **Backpropagate** (Patten et al. 2018), from the new node up to the root::

       Q_v = eta**tau_v * R_v + (1 / N_v) * (r_v + sum_{c in children(v)} N_c * Q_c)

   ``tau_v`` is the node's depth (root 0), ``R_v`` its leg's reward, ``N_v`` its visits (one for its
   own simulation plus one per simulation below it, so ``N_v = 1 + sum N_c``) and ``r_v`` its
   simulation value: the mean over its rollouts of ``sum_k eta**(tau_v + k) R_k`` (k = 1, 2, ...),
   the rollout's k-th leg discounted at the depth it would have in the tree, so that ``r_v`` and
   the children's ``Q_c`` share one scale. ``eta`` (0.9) is the discount.

Rewards. A leg's reward is the paper's farthest-first reward summed over the features sampled on
it every ``reward_spacing_cells`` (2) cells: ``sum_j R_m(z_j; Z)`` with ``Z`` the features of the
path before the leg plus the leg's earlier samples (the paper's simulation value ``sum R_m(z_j;
Z_path)``). The root collects the feature at the start. Distances are between whitened features
(= Mahalanobis). The plan itself is evaluated (M_K) at ``problem.sample_spacing_m``.

Extracting the plan (``extract``). ``"greedy"``: descend from the root by the highest ``Q``
(ties: more visits) to a leaf, then follow the best rollout recorded from that leaf.
``"rollout"``: the full path (tree prefix plus rollout) with the highest undiscounted reward seen
in any rollout. A path whose rollout stopped at an obstacle before the budget was spent is then
completed: :data:`COMPLETION_ROLLOUTS` rollouts from its end that try the alternative headings at
every obstacle, the most rewarding appended. With ``cover`` (default; beyond the paper) the tree
prefix of each of the two may instead continue by coverage legs, greedy on M_K
(:func:`auvmission.planners.completion.complete_path`: towards the highest M_K decrease per metre, then
completed as above should it stop at an obstacle), when that continuation has the lower M_K and
spends the budget (or the rollout's does not either): the rollouts are the search's cheap
estimate of a node's value, not a plan, and their farthest-first policy keeps returning to the
most varied terrain (on a 600 m synthetic site with a 2000 m budget, bluerov2, 150 iterations
and 3 restarts over 8 seeds, M_K fell from 7.47 to 5.18 and every habitat class was visited on
every seed, M_H 1.0 from 0.78; on the Duxbury sample, sparus2, 2500 m, 3000 iterations, 1
restart, 5 seeds, M_K fell from 10.04 to 9.25, no seed worse). ``"best"`` (default): both, the
one with the lower M_K.
Every leg of the returned path passed the motion checks with its incoming heading, and its
length never exceeds the budget.

Anytime: ``stop.done(iterations)`` is checked every iteration; all randomness comes from the given
generator, so the same seed gives the same plan.

The units: :mod:`.tree` (the search tree, in arrays, and the backup), :mod:`.rollouts` (the
action policy, the rollouts and the leg rewards), :mod:`.search` (one plan's state: select,
expand, simulate), :mod:`.extract` (the returned path) and :mod:`.kernels` (the compiled steps
of an iteration: the descent, the backup, an expansion's candidates, a round of rollout legs and
their acceptance, the samples' features and their rewards; each with a numpy reference that
gives the same numbers where numba is not installed).
"""

from __future__ import annotations

import math

from ..base import Checks, Param, Planner, PlanResult, register
from ..start import step_length_m
from .rollouts import ALT_OFFSETS_DEG, CHAIN_HORIZON, sequential_rewards
from .search import MAX_EXPAND_FAILURES, MCTSRun
from .tree import INITIAL_CAPACITY, NODE_ARRAY_BYTES, SearchTree

__all__ = ["ALT_OFFSETS_DEG", "CHAIN_HORIZON", "InfoMCTS", "MAX_EXPAND_FAILURES", "SearchTree",
           "sequential_rewards"]


@register
class InfoMCTS(Planner):
    """Informative MCTS over the feature space; see the module docstring."""

    name = "mcts"
    checks = Checks(iterations=40, quality_iterations=300, habitat_iterations=150)
    parameters = {
        "c_uct": Param(math.sqrt(2.0), "UCT exploration constant C on values normalised to "
                                       "[0, 1]", float, low=0.0),
        "eta": Param(0.9, "discount of the Patten backup: a node at depth tau counts eta**tau",
                     float, low=0.0, high=1.0, low_open=True),
        "max_children": Param(5, "most children (actions) per node", int, low=1, high=1000),
        "min_sibling_angle_deg": Param(20.0, "least heading difference between sibling "
                                             "actions (deg)", float, low=0.0, high=180.0,
                                       high_open=True),
        "n_rollouts": Param(4, "rollouts per iteration", int, low=1, high=10_000),
        "aim_probability": Param(0.5, "probability that an action aims at an informative "
                                      "location", float, low=0.0, high=1.0),
        "n_aim": Param(100, "locations compared when an expansion aims", int, low=1,
                       high=100_000),
        "n_aim_rollout": Param(10, "locations compared when a rollout step aims", int, low=1,
                               high=100_000),
        "aim_pool": Param(2000, "seeded pool of state-valid locations the aims are drawn from",
                          int, low=1, high=1_000_000),
        "rollout_retries": Param(0, "obstacles a rollout may meet and try the alternative "
                                    "headings at", int, low=0, high=1000),
        "reward_spacing_cells": Param(2.0, "spacing of the features that score legs, in cells",
                                      float, low=0.0, low_open=True),
        "min_step_fraction": Param(0.1, "shortest last step, as a fraction of the expansion "
                                        "distance", float, low=0.0, high=1.0, low_open=True),
        "normalise": Param("depth", "UCT value scale: 'depth' (running max per depth) or "
                                    "'root'", str, choices=("depth", "root")),
        "extract": Param("best", "returned path: 'greedy', 'rollout' or 'best' (lower M_K of "
                                 "both)", str, choices=("best", "greedy", "rollout")),
        "cover": Param(True, "a candidate's tree prefix may instead continue by coverage legs "
                             "(the continuation with the lower M_K is kept)", bool),
    }

    def _plan(self, problem, stop, rng) -> PlanResult:
        return MCTSRun(problem, self.params, rng).run(stop)

    def memory_estimate(self, problem, iterations: int) -> float:
        """The tree (:class:`.tree.SearchTree`: one node per iteration at most, each a row of
        its arrays and its leg's features every ``reward_spacing_cells`` in the feature store,
        both grown by doubling from room for :data:`.tree.INITIAL_CAPACITY` nodes, so up to
        three times that while they grow, and its best rollout continuation, up to the budget
        in expansions), one round of rollouts (the random draws of every step of every
        rollout, each comparing ``n_aim_rollout`` pool locations, the legs of a round, and the
        features sampled along them for their rewards) and the aim pool."""
        p = self.params
        budget = float(problem.budget_m)
        step = step_length_m(problem)
        dim = int(problem.space.n_features_)
        spacing = float(p["reward_spacing_cells"]) * float(problem.cell_size)
        legs = math.ceil(budget / step) + 2
        leg_feats = (math.ceil(step / spacing) + 1) * dim * 8.0
        node = 3.0 * (NODE_ARRAY_BYTES + leg_feats) + legs * 16.0 + 112 + 72
        k_max = legs + 2 * p["rollout_retries"]
        draws = p["n_rollouts"] * k_max * (p["n_aim_rollout"] * 16.0 + 200)
        round_legs = 2.0 * p["n_rollouts"] * (16 + k_max) * 64.0
        samples = p["n_rollouts"] * (budget / spacing + legs) * (dim * 24.0 + 48)
        path = legs * (leg_feats + 112) * 2
        pool = 8.0 * p["aim_pool"] * (8 + dim)
        first = INITIAL_CAPACITY * (NODE_ARRAY_BYTES + leg_feats)  # the arrays' first size
        return (node * (int(iterations) + 1) + first + draws + round_legs + samples + path
                + pool)
