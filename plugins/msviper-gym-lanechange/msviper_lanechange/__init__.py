"""msviper-gym-lanechange: find and fix lane-change weaving in highway-env decision trees.

A third-party msviper-gym plugin (registered through the entry-point groups
``msviper_gym.detectors`` and ``msviper_gym.modifiers``), written against the public API only:
:mod:`msviper_gym.plugins` for the contract, :func:`msviper_gym.evaluation.evaluate` to run the
tree, and the tree's edit methods.

Lane-change oscillation
    In an episode's actions, the lane changes are the steps whose action is ``lane_left`` or
    ``lane_right`` (highway-env's ``DiscreteMetaAction``: ids 0 and 2). ``count`` consecutive
    lane changes (other actions may lie between them) that alternate in direction and all fall
    within ``window`` steps (the last one less than ``window`` steps after the first) are an
    oscillation: every step from the first to the last is an *oscillating* step, and each lane
    change of it after the first is a *reversing* one (it undoes the lane change before it).
    With the defaults (``window=3``, ``count=2``) a lane change undone one or two steps later
    (LEFT, RIGHT or LEFT, IDLE, RIGHT; at highway-fast-v0's 1 Hz policy, within 2 s) is an
    oscillation, and an overtake (LEFT, FASTER, FASTER, RIGHT) is not.
    :func:`weaving_masks` computes both masks; :func:`oscillation_rate` the share of
    oscillating steps over episodes.

Detector ``lanechange``
    Runs the tree in the env (``n_episodes`` episodes from ``seed``, the context's), marks the
    oscillating and reversing steps, and flags the leaves that issued a reversing lane change,
    most reversals first. Its findings carry every visited state (``findings.data["visits"]``,
    a :class:`LaneVisits`) for the modifier.

Modifier ``lanechange``
    Gives each flagged leaf a lane-keeping action: ``IDLE`` (option ``replacement="idle"``, the
    default), or ``replacement="previous"``: the action the car took last before the reversing
    lane changes (the most common one over the leaf's reversals, lane changes skipped; ``IDLE``
    when there is none). With ``split=True`` (the default), a leaf whose visits also include
    lane changes outside any oscillation is split first by the single threshold that best
    separates its oscillating visits from its other visits (a depth-1 CART, scikit-learn, seeded
    by the context's seed), and only the side holding the larger share of oscillating visits is
    changed, so the leaf's lane changes outside any oscillation (an overtake, a merge) are kept.
    The labels of the split are "inside an oscillation" (the first lane change of a weave
    included), not "reversing": a weave's first lane change is as much part of it as the ones
    that undo it, and a leaf that only starts weaves must not keep them. Without such a split
    (``split=False``, every visit oscillates, or no threshold separates them) the whole leaf is
    changed.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import NDArray

from msviper_gym.plugins import DetectionContext, Finding, Findings, PluginError
from msviper_gym.tree import DecisionTree

__all__ = [
    "DEFAULTS",
    "LaneChangeDetector",
    "LaneChangeModifier",
    "LaneChangeOptionError",
    "LaneVisits",
    "collect_visits",
    "oscillation_rate",
    "weaving_masks",
]
__version__ = "0.1.0"

#: highway-env's DiscreteMetaAction ids (``ACTIONS_ALL``): LANE_LEFT, IDLE, LANE_RIGHT.
LANE_LEFT, IDLE, LANE_RIGHT = 0, 1, 2

#: The options both plugins declare, with their defaults.
DEFAULTS: Mapping[str, Any] = {
    "window": 3,
    "count": 2,
    "lane_left": LANE_LEFT,
    "lane_right": LANE_RIGHT,
    "idle": IDLE,
}


class LaneChangeOptionError(PluginError, ValueError):
    """A lanechange option of the wrong type or out of range."""


# --------------------------------------------------------------------------- the predicate
def weaving_masks(
    actions: Sequence[int] | NDArray[np.integer],
    *,
    window: int = 3,
    count: int = 2,
    lane_left: int = LANE_LEFT,
    lane_right: int = LANE_RIGHT,
) -> tuple[NDArray[np.bool_], NDArray[np.bool_]]:
    """``(oscillating, reversing)`` step masks of one episode's actions (module docstring).

    >>> osc, rev = weaving_masks([1, 0, 1, 2, 3, 3, 0])
    >>> osc.astype(int).tolist(), rev.astype(int).tolist()
    ([0, 1, 1, 1, 0, 0, 0], [0, 0, 0, 1, 0, 0, 0])
    """
    a = np.asarray(actions, dtype=np.int64).reshape(-1)
    n = a.shape[0]
    oscillating = np.zeros(n, dtype=bool)
    reversing = np.zeros(n, dtype=bool)
    steps = np.flatnonzero((a == lane_left) | (a == lane_right))
    if steps.shape[0] < count:
        return oscillating, reversing
    direction = np.where(a[steps] == lane_right, 1, -1)
    # alternating[j]: lane change j goes the other way from lane change j - 1
    alternating = np.zeros(steps.shape[0], dtype=bool)
    alternating[1:] = direction[1:] != direction[:-1]
    for j in range(count - 1, steps.shape[0]):
        first = j - count + 1
        if alternating[first + 1 : j + 1].all() and steps[j] - steps[first] < window:
            oscillating[steps[first] : steps[j] + 1] = True
            reversing[steps[first + 1 : j + 1]] = True
    return oscillating, reversing


def oscillation_rate(
    episodes: Sequence[Sequence[int] | NDArray[np.integer]], **options: Any
) -> float | None:
    """Share of all steps of ``episodes`` (each an action sequence) that oscillate
    (:func:`weaving_masks` with ``options``); ``None`` for no steps."""
    marked = total = 0
    for actions in episodes:
        osc, _ = weaving_masks(actions, **options)
        marked += int(osc.sum())
        total += int(osc.shape[0])
    return marked / total if total else None


# --------------------------------------------------------------------------- options
def _int(context: DetectionContext, name: str, low: int) -> int:
    value = context.option(name, DEFAULTS[name])
    if isinstance(value, bool) or not isinstance(value, (int, np.integer)) or value < low:
        raise LaneChangeOptionError(f"option {name!r} must be an integer >= {low}, got {value!r}")
    return int(value)


def _options(context: DetectionContext, n_actions: int) -> dict[str, int]:
    opts = {"window": _int(context, "window", 2), "count": _int(context, "count", 2)}
    for name in ("lane_left", "lane_right", "idle"):
        opts[name] = _int(context, name, 0)
        if opts[name] >= n_actions:
            raise LaneChangeOptionError(
                f"option {name!r} is action {opts[name]}, but the tree has {n_actions} actions "
                f"(0..{n_actions - 1}); give the ids of your env's actions"
            )
    if len({opts["lane_left"], opts["lane_right"], opts["idle"]}) < 3:
        raise LaneChangeOptionError(
            "options 'lane_left', 'lane_right' and 'idle' must be three different actions, got "
            f"{opts['lane_left']}, {opts['lane_right']}, {opts['idle']}"
        )
    return opts


def _mask_options(opts: Mapping[str, int]) -> dict[str, int]:
    return {k: opts[k] for k in ("window", "count", "lane_left", "lane_right")}


# --------------------------------------------------------------------------- rollouts
@dataclass(frozen=True)
class LaneVisits:
    """Every step of the detection episodes: state, action, leaf, the two masks, and the last
    action before the step that was not a lane change (``-1`` when there was none)."""

    states: NDArray[Any]
    actions: NDArray[np.int64]
    leaves: NDArray[np.int64]
    oscillating: NDArray[np.bool_]
    reversing: NDArray[np.bool_]
    previous_keep: NDArray[np.int64]
    episode: NDArray[np.int64]
    seeds: tuple[int, ...]


def _previous_keep(actions: NDArray[np.int64], lane: tuple[int, int]) -> NDArray[np.int64]:
    out = np.full(actions.shape[0], -1, dtype=np.int64)
    last = -1
    for t, a in enumerate(actions.tolist()):
        out[t] = last
        if a not in lane:
            last = a
    return out


def collect_visits(
    tree: DecisionTree,
    make_env: Any,
    scenario: str | None,
    seeds: Sequence[int],
    opts: Mapping[str, int],
    max_steps: int | None = None,
) -> LaneVisits:
    """Run ``tree`` for one episode per seed (the evaluation runner, observations recorded) and
    mark its oscillating and reversing steps."""
    from msviper_gym.evaluation import evaluate

    seeds = [int(s) for s in seeds]
    run = evaluate(tree, make_env, scenario, seeds=seeds, max_steps=max_steps, record=("obs",))
    parts: dict[str, list[NDArray[Any]]] = {k: [] for k in ("s", "a", "o", "r", "p", "e")}
    lane = (opts["lane_left"], opts["lane_right"])
    for k, ep in enumerate(run.recordings):
        if not ep.length:
            continue
        acts = np.asarray(ep.actions, dtype=np.int64)
        osc, rev = weaving_masks(acts, **_mask_options(opts))
        parts["s"].append(np.asarray(ep.obs).reshape(ep.length, -1))
        parts["a"].append(acts)
        parts["o"].append(osc)
        parts["r"].append(rev)
        parts["p"].append(_previous_keep(acts, lane))
        parts["e"].append(np.full(ep.length, k, dtype=np.int64))
    if not parts["s"]:
        raise PluginError("the lanechange detection episodes recorded no steps")
    states = np.concatenate(parts["s"])
    return LaneVisits(
        states=states,
        actions=np.concatenate(parts["a"]),
        leaves=np.asarray(tree.apply(states), dtype=np.int64),
        oscillating=np.concatenate(parts["o"]),
        reversing=np.concatenate(parts["r"]),
        previous_keep=np.concatenate(parts["p"]),
        episode=np.concatenate(parts["e"]),
        seeds=tuple(seeds),
    )


# --------------------------------------------------------------------------- the plugins
class LaneChangeDetector:
    """Leaves that issue lane changes reversing the one just before (see the module docstring).

    Options: ``window`` (steps, default 3), ``count`` (alternating lane changes, default 2),
    ``lane_left`` / ``lane_right`` / ``idle`` (action ids, default highway-env's 0 / 2 / 1),
    ``max_steps`` (default: the env's horizon). Episodes and seeds come from the context.
    """

    name = "lanechange"
    description = "leaves that undo a lane change within a short window (LEFT/RIGHT weaving)"
    requires: tuple[str, ...] = ()
    needs_env = True
    target_metric = "lane_change_oscillation_rate"
    options: Mapping[str, Any] = {**DEFAULTS, "max_steps": None}
    # checked against the env's actions by the pipeline before any episode runs
    action_options = ("lane_left", "lane_right", "idle")

    def detect(self, context: DetectionContext) -> Findings:
        """Run the tree and flag the leaves of the reversing lane changes."""
        factory = context.require_env(by=f"detector {self.name!r}")
        tree = context.tree
        opts = _options(context, tree.n_actions)
        max_steps = context.option("max_steps")
        if max_steps is not None and (
            isinstance(max_steps, bool) or not isinstance(max_steps, (int, np.integer))
            or max_steps < 1
        ):
            raise LaneChangeOptionError(
                f"option 'max_steps' must be an integer >= 1, got {max_steps!r}"
            )
        if isinstance(context.n_episodes, bool) or context.n_episodes < 1:
            raise LaneChangeOptionError(f"n_episodes must be >= 1, got {context.n_episodes!r}")
        seeds = [context.seed + k for k in range(int(context.n_episodes))]
        visits = collect_visits(tree, factory, context.scenario, seeds, opts, max_steps)
        counts = []
        for leaf in np.unique(visits.leaves[visits.reversing]).tolist():
            at = visits.leaves == leaf
            counts.append((leaf, int(np.count_nonzero(at & visits.reversing)),
                           int(np.count_nonzero(at & ~visits.reversing))))
        counts.sort(key=lambda c: (-c[1], c[0]))
        items = [
            Finding(
                node=leaf,
                reason=f"{n_rev} of {n_rev + n_other} visits reverse the lane change before "
                       f"(action {int(tree.action[leaf])})",
                evidence={
                    "action": int(tree.action[leaf]),
                    "n_reversing_visits": n_rev,
                    "n_other_visits": n_other,
                    "reversing_share": n_rev / (n_rev + n_other),
                },
            )
            for leaf, n_rev, n_other in counts
        ]
        n = int(visits.actions.shape[0])
        lane = np.isin(visits.actions, [opts["lane_left"], opts["lane_right"]])
        summary = {
            "scenario": context.scenario,
            "seeds": seeds,
            **_mask_options(opts),
            "total_steps": n,
            "lane_changes": int(lane.sum()),
            "reversing_lane_changes": int(visits.reversing.sum()),
            "oscillating_steps": int(visits.oscillating.sum()),
            "lane_change_oscillation_rate": float(visits.oscillating.mean()) if n else 0.0,
            "n_leaves_visited": int(np.unique(visits.leaves).shape[0]),
            "n_flagged": len(items),
        }
        return Findings(self.name, items, summary, data={"visits": visits})


REPLACEMENTS = ("idle", "previous")


class LaneChangeModifier:
    """Make flagged leaves keep their lane (see the module docstring).

    Options: ``replacement`` (``"idle"``, the default, or ``"previous"``), ``split`` (default
    true), and the action ids the detector declares.
    """

    name = "lanechange"
    description = "flagged leaves (or their reversing side) keep the lane instead (IDLE)"
    options: Mapping[str, Any] = {"replacement": "idle", "split": True, **DEFAULTS}
    action_options = ("lane_left", "lane_right", "idle")

    def modify(
        self, tree: DecisionTree, findings: Findings, context: DetectionContext
    ) -> dict[str, Any]:
        """Edit every flagged leaf; returns per-node notes."""
        visits = findings.data.get("visits")
        if not isinstance(visits, LaneVisits):
            raise PluginError(
                f"modifier {self.name!r} needs the visits that detector 'lanechange' records "
                f"(findings.data['visits']); got findings of {findings.detector!r} without them"
            )
        opts = _options(context, tree.n_actions)
        replacement = context.option("replacement", "idle")
        if replacement not in REPLACEMENTS:
            raise LaneChangeOptionError(
                f"option 'replacement' must be one of {list(REPLACEMENTS)}, got {replacement!r}"
            )
        split = context.option("split", True)
        if not isinstance(split, (bool, np.bool_)):
            raise LaneChangeOptionError(f"option 'split' must be true or false, got {split!r}")
        lane = (opts["lane_left"], opts["lane_right"])
        notes: dict[str, Any] = {}
        for node in dict.fromkeys(findings.nodes):
            if not tree.is_leaf[node]:
                notes[str(node)] = {"skipped": "not a leaf"}
                continue
            action = int(tree.action[node])
            at = visits.leaves == node
            rev = visits.reversing[at]
            if action not in lane or not rev.any():
                notes[str(node)] = {"skipped": f"action {action} issued no reversing lane change"}
                continue
            new = opts["idle"]
            if replacement == "previous":
                before = visits.previous_keep[at][rev]
                before = before[(before >= 0) & (before < tree.n_actions)]
                if before.size:
                    values, n = np.unique(before, return_counts=True)
                    new = int(values[np.argmax(n)])  # ties: the smallest id
            # the leaf's lane changes inside an oscillation (the first of a weave included)
            # against those outside any: only the latter are legitimate lane changes to keep
            osc = visits.oscillating[at]
            cut = None
            if split and not osc.all():
                cut = _best_split(visits.states[at], osc, context.seed)
            if cut is None:
                tree.set_leaf_action(node, new)
                notes[str(node)] = {"action": [action, new], "split": False,
                                    "all_visits_oscillate": bool(osc.all())}
                continue
            feature, threshold, rev_left = cut
            left, right = tree.split_leaf(
                node, feature=feature, threshold=threshold,
                left_action=new if rev_left else action, right_action=action if rev_left else new,
            )
            notes[str(node)] = {
                "action": [action, new], "split": True, "feature": feature,
                "feature_name": tree.feature_names[feature], "threshold": threshold,
                "changed_leaf": left if rev_left else right,
                "kept_leaf": right if rev_left else left,
            }
        return notes


def _best_split(
    states: NDArray[Any], reversing: NDArray[np.bool_], seed: int
) -> tuple[int, float, bool] | None:
    """``(feature, threshold, flagged_side_is_left)`` of a depth-1 CART separating the flagged
    visits (``reversing``: the oscillating ones), ``None`` when no threshold splits the visits."""
    from sklearn.tree import DecisionTreeClassifier

    clf = DecisionTreeClassifier(max_depth=1, random_state=int(seed))
    clf.fit(np.asarray(states, dtype=np.float32), reversing.astype(np.int64))
    t = clf.tree_
    if t.node_count < 3:
        return None
    col = int(np.flatnonzero(clf.classes_ == 1)[0])
    left, right = int(t.children_left[0]), int(t.children_right[0])
    share = t.value[:, 0, :] / t.value[:, 0, :].sum(axis=1, keepdims=True)
    return int(t.feature[0]), float(t.threshold[0]), bool(share[left, col] >= share[right, col])
