"""Oscillation: leaves active while the robot turns left-right-left (Algorithms 4 and 5).

Detection (Algorithm 4)
-----------------------
The tree drives the env for ``n_e`` episodes (episode ``k`` reset with ``seed + k``, through
the rollout engine). At every step the last ``L`` (state, action) pairs form a window ``H^L``;
when the predicate ``F_O(H^L)`` holds, every state of the window counts as oscillating.
Per leaf, the states visited there are split into ``O_C`` (inside at least one oscillating
window) and ``O_X`` (inside none), and the leaves with a non-empty ``O_C`` are flagged.

``F_O`` is any callable ``F_O(states, actions) -> bool`` over the window's ``(k, n_features)``
states and ``(k,)`` actions (``k <= L``: the first windows of an episode are shorter). The
default, :class:`TurnReversal`, is the 5-action rule of the authors' public env (the same rule
as :func:`msviper_gym.evaluation.oscillation_mask`): the first two turns agree, the last two
agree, both non-zero and of opposite sign. Option ``predicate="reversal"`` takes
:class:`AngularReversal` instead: turning back and forth with magnitude, the rule of
:func:`msviper_gym.metrics.reversal_mask` (two reversals of at least ω_max within 10 steps),
which, unlike the sign rule, no longer holds once a leaf's turn is slowed from 1.0 to 0.4 on
both sides of a reversal; ``predicate="sign"`` names the default. With the reversal rule the
whole window ``H^L`` of a hit is marked (Algorithm 4), so the detector marks at least the steps
``reversal_mask`` marks, and up to ``L`` − 3 more before them.

Interpretation: in the paper's loop a state is added to ``O_X`` when the window ending at it
does not oscillate, and to ``O_C`` when a later window containing it does, so it can end in
both. The algorithm's own comment ("all states visited on this node are oscillation") says
what ``O_X`` is meant to be, and we take that: a state inside any oscillating window is in
``O_C`` only. With the default predicate the marked states are exactly those of
``oscillation_mask``, so the detector agrees with the evaluation's oscillation rate.

Fix (Algorithm 5)
-----------------
For each flagged leaf with action ``a`` and its reduced-magnitude counterpart ``r(a)``
(:meth:`~msviper_gym.actions.ActionTable.reduced`: full speeds 1.0 become 0.4):

* if ``O_X`` is empty (every visit oscillated) or option ``z`` is set, the leaf's action
  becomes ``r(a)``;
* else the leaf is split by the best single split separating ``O_C`` from ``O_X``: a depth-1
  CART (scikit-learn, Gini, seeded) fitted on the leaf's visited states, labelled by
  oscillation. The new leaf on the side holding the larger share of ``O_C`` gets ``r(a)``,
  the other keeps ``a``. When no split separates them (identical states), the whole leaf
  gets ``r(a)``;
* a leaf whose action has no slower counterpart (stop, pure slow actions) is left alone.
"""

from __future__ import annotations

from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import NDArray

from msviper_gym.actions import ActionTable
from msviper_gym.errors import unknown_name_message
from msviper_gym.evaluation import (
    OSCILLATION_WINDOW,
    angular_fractions,
    oscillation_mask,
    reversal_mask,
)
from msviper_gym.fixes._common import (
    FindingsError,
    OptionError,
    ensure_action,
    option_bool,
    option_int,
)
from msviper_gym.fixes.contract import DetectionContext, Finding, Findings
from msviper_gym.tree import DecisionTree

__all__ = [
    "PREDICATES",
    "AngularReversal",
    "OscillationDetector",
    "OscillationModifier",
    "OscillationVisits",
    "Predicate",
    "TurnReversal",
    "collect_visits",
    "mark_windows",
]

#: ``F_O(states, actions) -> bool`` over one window of (state, action) pairs.
Predicate = Callable[[NDArray[Any], NDArray[np.int64]], bool]


class TurnReversal:
    """The authors' oscillation rule as a window predicate ``F_O`` (see the module docstring).

    Parameters
    ----------
    actions:
        The action table (or an ``(n, 2)`` array of (linear, angular) fractions) that gives
        each action id its turn direction.
    """

    def __init__(self, actions: ActionTable | NDArray[np.float64]) -> None:
        angular = angular_fractions(actions)
        if angular is None:
            raise OptionError("TurnReversal needs an action table with angular speeds")
        self.angular = angular

    def __call__(self, states: NDArray[Any], actions: NDArray[np.int64]) -> bool:
        """Whether some 5-action run inside the window reverses its turn."""
        a = np.asarray(actions, dtype=np.int64)
        if a.shape[0] < OSCILLATION_WINDOW:
            return False
        return bool(oscillation_mask(self.angular[a]).any())

    def __repr__(self) -> str:
        return "TurnReversal()"


class AngularReversal:
    """Turning back and forth as a window predicate ``F_O``: whether
    :func:`msviper_gym.metrics.reversal_mask` marks a step of the window's turns (two
    reversals of at least ω_max within 10 steps, by default).

    Parameters
    ----------
    actions:
        The action table (or ``(n, 2)`` fractions) that gives each action its angular speed
        as a fraction of ω_max.
    """

    def __init__(self, actions: ActionTable | NDArray[np.float64]) -> None:
        angular = angular_fractions(actions)
        if angular is None:
            raise OptionError("AngularReversal needs an action table with angular speeds")
        self.angular = angular

    def __call__(self, states: NDArray[Any], actions: NDArray[np.int64]) -> bool:
        """Whether the window's turns go back and forth."""
        a = np.asarray(actions, dtype=np.int64)
        if a.shape[0] < 3:
            return False
        return bool(reversal_mask(self.angular[a]).any())

    def __repr__(self) -> str:
        return "AngularReversal()"


#: Names option ``predicate`` accepts, and the predicate each builds from an action table.
PREDICATES: dict[str, Callable[[Any], Predicate]] = {
    "sign": TurnReversal,
    "reversal": AngularReversal,
}


def mark_windows(
    states: NDArray[Any], actions: NDArray[np.int64], predicate: Predicate, window: int
) -> NDArray[np.bool_]:
    """Mark the steps of one episode that lie inside a window where ``predicate`` holds.

    The window at step ``t`` is steps ``max(0, t - window + 1) .. t`` (the queue ``H^L`` of
    Algorithm 4).
    """
    n = int(np.asarray(actions).shape[0])
    mask = np.zeros(n, dtype=bool)
    for t in range(n):
        lo = max(0, t - window + 1)
        if predicate(states[lo : t + 1], actions[lo : t + 1]):
            mask[lo : t + 1] = True
    return mask


@dataclass(frozen=True)
class OscillationVisits:
    """Every step of the detection episodes: the state, action, leaf and oscillation flag.

    Row ``i`` is step ``step[i]`` of episode ``episode[i]`` (reset with ``seeds[episode[i]]``).
    ``O_C(leaf)`` is ``states[(leaves == leaf) & oscillating]``, ``O_X(leaf)`` the rest.
    """

    states: NDArray[Any]
    actions: NDArray[np.int64]
    leaves: NDArray[np.int64]
    oscillating: NDArray[np.bool_]
    episode: NDArray[np.int64]
    step: NDArray[np.int64]
    seeds: tuple[int, ...]

    def o_c(self, leaf: int) -> NDArray[Any]:
        """The oscillating states visited at ``leaf``."""
        return self.states[(self.leaves == leaf) & self.oscillating]

    def o_x(self, leaf: int) -> NDArray[Any]:
        """The other states visited at ``leaf``."""
        return self.states[(self.leaves == leaf) & ~self.oscillating]


def collect_visits(
    tree: DecisionTree,
    make_env: Any,
    scenario: str | None,
    seeds: Sequence[int],
    *,
    predicate: Predicate,
    window: int = OSCILLATION_WINDOW,
    max_steps: int | None = None,
) -> OscillationVisits:
    """Run ``tree`` for one episode per seed and mark the oscillating steps (Algorithm 4).

    The episodes come from the evaluation runner (:func:`msviper_gym.evaluation.evaluate`,
    observations recorded; at most ``max_steps`` steps, by default the env's horizon)."""
    from msviper_gym.evaluation import evaluate
    from msviper_gym.rollouts import StudentActor

    seeds = [int(s) for s in seeds]
    run = evaluate(
        StudentActor(tree), make_env, scenario, seeds=seeds,
        max_steps=None if max_steps is None else int(max_steps), record=("obs",),
    )
    episodes = run.recordings
    states, actions, osc, ep_idx, steps = [], [], [], [], []
    for k, ep in enumerate(episodes):
        if ep.length == 0:
            continue
        obs = np.asarray(ep.obs).reshape(ep.length, -1)
        states.append(obs)
        actions.append(ep.actions)
        osc.append(mark_windows(obs, ep.actions, predicate, window))
        ep_idx.append(np.full(ep.length, k, dtype=np.int64))
        steps.append(np.arange(ep.length, dtype=np.int64))
    if not states:
        raise FindingsError("the detection episodes recorded no steps")
    all_states = np.concatenate(states)
    return OscillationVisits(
        states=all_states,
        actions=np.concatenate(actions),
        leaves=tree.apply(all_states),
        oscillating=np.concatenate(osc),
        episode=np.concatenate(ep_idx),
        step=np.concatenate(steps),
        seeds=tuple(seeds),
    )


class OscillationDetector:
    """Leaves visited inside oscillating windows of real episodes (Algorithm 4).

    Options: ``window`` (``L``, default 5), ``predicate`` (``F_O``: a callable, or a name of
    :data:`PREDICATES`: ``"sign"``, the default, :class:`TurnReversal`; ``"reversal"``,
    :class:`AngularReversal`, built from the context's action table), ``max_steps`` (default:
    the env's horizon). Episodes and seeds come from the context (``n_episodes``, ``seed``).
    ``target_metric`` names the sign rule's rate; with ``"reversal"`` the matching measure is
    ``reversal_oscillation_rate`` (in every evaluation summary).
    """

    name = "oscillation"
    description = "leaves visited while the robot oscillates left-right, from rollouts (Alg. 4)"
    requires: tuple[str, ...] = ()
    needs_env = True
    target_metric = "oscillation_rate"
    options: Mapping[str, Any] = {"window": OSCILLATION_WINDOW, "predicate": None, "max_steps": None}

    def detect(self, context: DetectionContext) -> Findings:
        """Run the tree and flag the leaves with oscillating visits."""
        factory = context.require_env(by=f"detector {self.name!r}")
        window = option_int(context.option("window", OSCILLATION_WINDOW), "window", low=1)
        predicate = context.option("predicate")
        if isinstance(predicate, str):
            if predicate not in PREDICATES:
                raise OptionError(unknown_name_message("predicate", predicate, PREDICATES))
            predicate = None if predicate == "sign" else PREDICATES[predicate](context.actions)
        if predicate is None:
            if window < OSCILLATION_WINDOW:
                raise OptionError(
                    f"the default predicate looks at {OSCILLATION_WINDOW} actions; option "
                    f"'window' must be >= {OSCILLATION_WINDOW}, got {window}"
                )
            predicate = TurnReversal(context.actions)
        elif not callable(predicate):
            raise OptionError(f"option 'predicate' must be callable, got {predicate!r}")
        max_steps = context.option("max_steps")
        if max_steps is not None:
            max_steps = option_int(max_steps, "max_steps", low=1)
        n_episodes = option_int(context.n_episodes, "n_episodes", low=1)
        seeds = [context.seed + k for k in range(n_episodes)]
        tree = context.tree
        visits = collect_visits(
            tree, factory, context.scenario, seeds,
            predicate=predicate, window=window, max_steps=max_steps,
        )
        flagged = np.unique(visits.leaves[visits.oscillating])
        counts = []
        for leaf in flagged.tolist():
            at = visits.leaves == leaf
            n_c = int(np.count_nonzero(at & visits.oscillating))
            n_x = int(np.count_nonzero(at & ~visits.oscillating))
            counts.append((leaf, n_c, n_x))
        counts.sort(key=lambda c: (-c[1], c[0]))
        items = [
            Finding(
                node=leaf,
                reason=(
                    f"{n_c} of {n_c + n_x} visits inside oscillating windows "
                    f"(action {int(tree.action[leaf])})"
                ),
                evidence={
                    "action": int(tree.action[leaf]),
                    "n_oscillating_visits": n_c,
                    "n_other_visits": n_x,
                    "oscillating_share": n_c / (n_c + n_x),
                },
            )
            for leaf, n_c, n_x in counts
        ]
        n = int(visits.oscillating.shape[0])
        summary = {
            "scenario": context.scenario,
            "seeds": list(seeds),
            "window": window,
            "predicate": repr(predicate),
            "total_steps": n,
            "oscillating_steps": int(visits.oscillating.sum()),
            "oscillation_rate": float(visits.oscillating.mean()) if n else 0.0,
            "n_leaves_visited": int(np.unique(visits.leaves).shape[0]),
            "n_flagged": len(items),
        }
        return Findings(self.name, items, summary, data={"visits": visits})


class OscillationModifier:
    """Slow down, or split, each oscillating leaf (Algorithm 5; see the module docstring).

    Options: ``z`` (default false: split leaves with non-oscillating visits; true: always
    change the whole leaf's action).
    """

    name = "oscillation"
    description = "give oscillating leaves (or their oscillating side) a slower action (Alg. 5)"
    options: Mapping[str, Any] = {"z": False}

    def modify(
        self, tree: DecisionTree, findings: Findings, context: DetectionContext
    ) -> dict[str, Any]:
        """Edit every flagged leaf; returns per-node notes."""
        visits = findings.data.get("visits")
        if not isinstance(visits, OscillationVisits):
            raise FindingsError(
                f"modifier {self.name!r} needs the visited states that detector 'oscillation' "
                f"records (findings.data['visits']); got findings of {findings.detector!r} "
                "without them"
            )
        z = option_bool(context.option("z", False), "z")
        table = context.actions
        notes: dict[str, Any] = {}
        for node in dict.fromkeys(findings.nodes):
            if not tree.is_leaf[node]:
                notes[str(node)] = {"skipped": "not a leaf"}
                continue
            action = int(tree.action[node])
            slow = table.reduced(action) if action < table.n else action
            if slow == action:
                notes[str(node)] = {"skipped": f"action {action} has no slower counterpart"}
                continue
            at = visits.leaves == node
            if not at.any():
                notes[str(node)] = {"skipped": "no recorded visits"}
                continue
            osc = visits.oscillating[at]
            ensure_action(tree, slow, table)
            if z or osc.all():
                tree.set_leaf_action(node, slow)
                notes[str(node)] = {"action": slow, "split": False, "all_visits_oscillate": True}
                continue
            split = _best_split(visits.states[at], osc, context.seed)
            if split is None:
                tree.set_leaf_action(node, slow)
                notes[str(node)] = {
                    "action": slow, "split": False, "reason": "no split separates O_C from O_X",
                }
                continue
            feature, threshold, c_left = split
            left, right = tree.split_leaf(
                node,
                feature=feature,
                threshold=threshold,
                left_action=slow if c_left else action,
                right_action=action if c_left else slow,
            )
            notes[str(node)] = {
                "split": True,
                "feature": feature,
                "feature_name": tree.feature_names[feature],
                "threshold": threshold,
                "oscillating_leaf": left if c_left else right,
                "other_leaf": right if c_left else left,
                "action": slow,
            }
        return notes


def _best_split(
    states: NDArray[Any], oscillating: NDArray[np.bool_], seed: int
) -> tuple[int, float, bool] | None:
    """``(feature, threshold, oscillating_side_is_left)`` of a depth-1 CART, ``None`` if no
    split exists."""
    from sklearn.tree import DecisionTreeClassifier

    clf = DecisionTreeClassifier(max_depth=1, random_state=int(seed))
    clf.fit(states, oscillating.astype(np.int64))
    t = clf.tree_
    if t.node_count < 3:
        return None
    col = int(np.flatnonzero(clf.classes_ == 1)[0])
    left, right = int(t.children_left[0]), int(t.children_right[0])
    share = t.value[:, 0, :] / t.value[:, 0, :].sum(axis=1, keepdims=True)
    return int(t.feature[0]), float(t.threshold[0]), bool(share[left, col] >= share[right, col])
