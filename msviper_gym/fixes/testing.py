"""Checks for plugin authors: does my detector or modifier keep the contract?

.. code-block:: python

    from msviper_gym.testing import check_detector, check_modifier

    def test_my_plugin():
        findings = check_detector(MyDetector())
        check_modifier(MyModifier(), detector=MyDetector())

Each check first verifies the members the contract asks for
(:mod:`msviper_gym.fixes.contract`) and that the name is not one of msviper-gym's built-ins
(discovery would keep the built-in and skip the plugin), then runs the plugin through the
pipeline (:func:`~msviper_gym.fixes.pipeline.run_detector`,
:func:`~msviper_gym.fixes.pipeline.apply_modifier`) on a small synthetic tree and feature layout
(:func:`synthetic_tree`, :func:`synthetic_layout`; a 3-lag 2-ring 4-sector grid, goal, previous
action and roll/pitch rates at 4 lags, plus a generic feature for any other group the detector
``requires``) and, for detectors that run the tree, a small seeded env
(:class:`SyntheticNavEnv`). A failure raises :class:`PluginContractError` (a missing or malformed
member) or :class:`PluginCheckError` (the plugin misbehaved when run, or could not be
exercised), each naming the plugin, its distribution and the problem.

:func:`check_modifier` needs findings to work on: when the detector flags no node of the
synthetic tree, it fails rather than pass a modifier it never ran. Give it a tree that has such
nodes, built with :func:`build_tree`::

    tree, tags = build_tree(synthetic_layout(), ("goal_distance", 0.3, (3, "stop"), 2))
    check_modifier(MyModifier(), detector=MyDetector(),
                   context=DetectionContext.for_tree(tree))

These helpers are importable as :mod:`msviper_gym.testing` too.
"""

from __future__ import annotations

import json
from collections.abc import Iterable
from types import SimpleNamespace
from typing import Any, ClassVar

import gymnasium as gym
import numpy as np
from numpy.typing import NDArray

from msviper_gym.actions import EXPANDED_ACTIONS
from msviper_gym.fixes.contract import (
    DetectionContext,
    Finding,
    Findings,
    PluginContractError,
    PluginError,
    UnknownPluginError,
    contract_problems,
)
from msviper_gym.fixes.discovery import (
    BUILTIN_DISTRIBUTION,
    _value_of,
    builtin_entry_points,
    plugin_label,
    plugin_registry,
)
from msviper_gym.fixes.pipeline import Modification, apply_modifier, run_detector
from msviper_gym.layout import FeatureLayout
from msviper_gym.tree import DecisionTree

__all__ = [
    "PluginCheckError",
    "SyntheticNavEnv",
    "build_tree",
    "check_detector",
    "check_modifier",
    "synthetic_context",
    "synthetic_layout",
    "synthetic_tree",
]


class PluginCheckError(PluginError, AssertionError):
    """A plugin that keeps the contract's form but misbehaves when run."""


def _label(obj: Any, kind: str) -> str:
    return plugin_label(obj, kind)


def _check_contract(obj: Any, kind: str) -> None:
    problems = contract_problems(obj, kind)
    if problems:
        raise PluginContractError(f"{_label(obj, kind)} breaks the contract: " + "; ".join(problems))


def _check_name(obj: Any, kind: str) -> None:
    """Refuse a name that a built-in of the same kind has (unless ``obj`` is that built-in)."""
    builtin = builtin_entry_points(kind).get(obj.name)
    if builtin is not None and builtin != _value_of(obj):
        raise PluginCheckError(
            f"{_label(obj, kind)}: the name {obj.name!r} is taken by the built-in {kind} of "
            f"{BUILTIN_DISTRIBUTION} ({builtin}); discovery keeps the built-in and skips a "
            f"plugin of the same name, so choose another name"
        )


# --------------------------------------------------------------------------- synthetic data
def synthetic_layout(extra_groups: Iterable[str] = ()) -> FeatureLayout:
    """A small navigation layout: grid (3 lags × 2 rings × 4 sectors, sector 0 rightmost),
    ``goal_distance``, ``goal_angle``, ``prev_action``, and group ``imu`` with ``roll_rate`` /
    ``pitch_rate`` at lags 0..3; plus two features ``{g}[0]``, ``{g}[1]`` per extra group."""
    spec = SimpleNamespace(ring_edges=(0.1, 0.5, 1.0), n_sectors=4, near="clamp")
    parts = [
        FeatureLayout.grid(spec, history=3),
        FeatureLayout.goal(distance_high=5.0),
        FeatureLayout.prev_action(bounds=(0, EXPANDED_ACTIONS.n - 1)),
        FeatureLayout.from_names(["roll_rate", "pitch_rate"], "imu").stacked(4),
    ]
    base = parts[0] + parts[1] + parts[2] + parts[3]
    extra = [g for g in dict.fromkeys(extra_groups) if not base.has_group(g)]
    if extra:
        parts.append(FeatureLayout.concat(*(FeatureLayout.from_names([f"{g}[0]", f"{g}[1]"], g)
                                            for g in extra)))
    return FeatureLayout.concat(*parts)


def _split_value(layout: FeatureLayout, feature: int, rng: np.random.Generator) -> float:
    f = layout[feature]
    if f.group == "grid":
        return 0.5
    if f.name == "goal_distance":
        return float(rng.uniform(0.5, 4.0))
    if f.name == "prev_action":
        return float(rng.integers(0, EXPANDED_ACTIONS.n - 1)) + 0.5
    return float(np.round(rng.uniform(-0.8, 0.8), 3))


#: A node of :func:`build_tree`'s spec: a leaf action, ``(action, tag)``, or
#: ``(feature_name, threshold, left_spec, right_spec)``.
TreeSpec = Any


def build_tree(
    layout: FeatureLayout, spec: TreeSpec, *, action_names: Iterable[str] | None = None
) -> tuple[DecisionTree, dict[str, int]]:
    """Build a :class:`~msviper_gym.tree.DecisionTree` over ``layout`` from a nested spec.

    ``spec`` is a leaf action (``3``), a tagged leaf (``(3, "frozen")``), or a split
    ``("grid[l0,r0,s1]", 0.5, left, right)`` (``x <= 0.5`` goes left). Node ids follow the
    preorder. Returns the tree (with the layout and, by default, the expanded table's action
    names) and ``{tag: node id}``.

    >>> tree, tags = build_tree(synthetic_layout(), ("goal_angle", 0.0, (1, "right"), 5))
    >>> tree.n_nodes, tags
    (3, {'right': 1})
    """
    rows: list[list[float]] = []
    tags: dict[str, int] = {}

    def add(node: TreeSpec) -> int:
        i = len(rows)
        rows.append([-1, 0.0, -1, -1, 0])
        if isinstance(node, tuple) and len(node) == 4:
            name, thr, lo, hi = node
            rows[i][0], rows[i][1] = layout.index(name), float(thr)
            rows[i][2] = add(lo)
            rows[i][3] = add(hi)
            rows[i][4] = rows[int(rows[i][2])][4]
        elif isinstance(node, tuple) and len(node) == 2:
            rows[i][4] = int(node[0])
            tags[str(node[1])] = i
        else:
            rows[i][4] = int(node)
        return i

    add(spec)
    arr = np.array(rows, dtype=np.float64)
    names = tuple(action_names) if action_names is not None else EXPANDED_ACTIONS.names
    tree = DecisionTree(
        feature=arr[:, 0].astype(np.int64), threshold=arr[:, 1],
        left=arr[:, 2].astype(np.int64), right=arr[:, 3].astype(np.int64),
        action=arr[:, 4].astype(np.int64), n_features=len(layout),
        feature_names=layout.names, action_names=names, layout=layout.to_list(),
    )
    return tree, tags


#: Actions of the expanded table that turn right / left (for the synthetic tree's halves).
_RIGHT = tuple(a for a in range(EXPANDED_ACTIONS.n) if EXPANDED_ACTIONS.fractions[a, 1] < 0)
_LEFT = tuple(a for a in range(EXPANDED_ACTIONS.n) if EXPANDED_ACTIONS.fractions[a, 1] > 0)


def synthetic_tree(
    layout: FeatureLayout | None = None, *, depth: int = 6, seed: int = 0
) -> DecisionTree:
    """A small tree over ``layout`` (default :func:`synthetic_layout`) with known behaviours.

    The root sends ``goal_distance <= 0.3`` to a stop leaf (a freezing candidate: nothing else
    is tested on its path); the rest splits on ``goal_angle <= 0`` into a half whose leaves
    turn right and a half whose leaves turn left (so :class:`SyntheticNavEnv`'s turn inertia
    makes it oscillate), each grown to ``depth`` with seeded random splits (grid cells at 0.5,
    other features inside their range) and one stop or straight leaf in a few.
    """
    layout = layout if layout is not None else synthetic_layout()
    if depth < 3:
        raise ValueError(f"depth must be >= 3, got {depth}")
    rng = np.random.default_rng(seed)
    rows: list[list[float]] = []  # feature, threshold, left, right, action

    def new() -> int:
        rows.append([-1, 0.0, -1, -1, 0])
        return len(rows) - 1

    def split(i: int, f: int, t: float) -> tuple[int, int]:
        a, b = new(), new()
        rows[i][:4] = [f, t, a, b]
        return a, b

    def grow(i: int, d: int, actions: tuple[int, ...]) -> None:
        if d == 0:
            pool = (*actions, 3, 2, 6) if rng.random() < 0.3 else actions
            rows[i][4] = int(rng.choice(pool))
            return
        f = int(rng.integers(0, len(layout)))
        a, b = split(i, f, _split_value(layout, f, rng))
        grow(a, d - 1, actions)
        grow(b, d - 1, actions)

    root = new()
    near, far = split(root, layout.index("goal_distance"), 0.3)
    rows[near][4] = 3
    goal_right, goal_left = split(far, layout.index("goal_angle"), 0.0)
    grow(goal_right, depth - 2, _RIGHT)
    grow(goal_left, depth - 2, _LEFT)
    arr = np.array(rows, dtype=np.float64)
    n = arr.shape[0]
    return DecisionTree(
        feature=arr[:, 0].astype(np.int64), threshold=arr[:, 1],
        left=arr[:, 2].astype(np.int64), right=arr[:, 3].astype(np.int64),
        action=arr[:, 4].astype(np.int64), n_node_samples=np.full(n, 10, np.int64),
        n_features=len(layout), feature_names=layout.names,
        action_names=EXPANDED_ACTIONS.names, layout=layout.to_list(),
        metadata={"synthetic": True, "seed": seed},
    )


class SyntheticNavEnv(gym.Env):
    """A seeded toy env over :func:`synthetic_layout`'s observations (for plugin checks).

    Each step draws a fresh occupancy grid (the previous lags shift down), moves the goal
    angle with the chosen turn (with inertia, so steering hard at the goal overshoots), and
    makes roll/pitch rates grow with the linear speed. It
    reports ``is_success``/``collision``/``timeout`` like the navigation envs and ends after
    ``horizon`` steps.
    """

    metadata: ClassVar[dict[str, Any]] = {"render_modes": []}

    def __init__(self, layout: FeatureLayout | None = None, horizon: int = 30) -> None:
        self.feature_layout = layout if layout is not None else synthetic_layout()
        self.action_table = EXPANDED_ACTIONS
        self.action_space = gym.spaces.Discrete(EXPANDED_ACTIONS.n)
        n = len(self.feature_layout)
        self.observation_space = gym.spaces.Box(-np.inf, np.inf, (n,), np.float32)
        self.horizon = int(horizon)
        self._grid = self.feature_layout.grid_array()
        self._roll = self.feature_layout.indices(group="imu")
        self._obs = np.zeros(n, np.float32)
        self._t = 0
        self._turn = 0.0

    def _fresh_grid(self) -> NDArray[np.float32]:
        return (self.np_random.random(self._grid.shape[1:]) < 0.3).astype(np.float32)

    def reset(
        self, *, seed: int | None = None, options: dict[str, Any] | None = None
    ) -> tuple[NDArray[np.float32], dict[str, Any]]:
        super().reset(seed=seed)
        self._t = 0
        self._turn = 0.0
        obs = np.zeros_like(self._obs)
        g = self._fresh_grid()
        for lag in range(self._grid.shape[0]):
            obs[self._grid[lag]] = g
        layout = self.feature_layout
        obs[layout.index("goal_distance")] = self.np_random.uniform(1.0, 4.0)
        obs[layout.index("goal_angle")] = self.np_random.uniform(-1.0, 1.0)
        obs[self._roll] = self.np_random.normal(0.0, 0.2, self._roll.shape[0])
        self._obs = obs
        return obs.copy(), {}

    def step(
        self, action: int
    ) -> tuple[NDArray[np.float32], float, bool, bool, dict[str, Any]]:
        lin, ang = EXPANDED_ACTIONS.fractions[int(action)]
        obs = self._obs.copy()
        for lag in range(self._grid.shape[0] - 1, 0, -1):
            obs[self._grid[lag]] = obs[self._grid[lag - 1]]
        obs[self._grid[0]] = self._fresh_grid()
        layout = self.feature_layout
        i_d, i_a = layout.index("goal_distance"), layout.index("goal_angle")
        obs[i_d] = max(0.0, obs[i_d] - 0.1 * lin)
        self._turn = 0.7 * self._turn + 0.3 * ang  # turn inertia: bang-bang control overshoots
        obs[i_a] = float(np.clip(obs[i_a] - 0.25 * self._turn, -np.pi, np.pi))
        obs[layout.index("prev_action")] = float(action)
        rates = self._roll
        obs[rates[2:]] = obs[rates[:-2]]  # lags shift: (roll, pitch) pairs in lag order
        obs[rates[:2]] = self.np_random.normal(0.0, 0.1 + 0.5 * lin, 2)
        self._obs = obs
        self._t += 1
        success = bool(obs[i_d] <= 0.0)
        timeout = self._t >= self.horizon and not success
        info = {"is_success": success, "collision": False, "timeout": timeout}
        return obs.copy(), 0.1 * lin, success, timeout, info


def _make_synthetic_env(layout: FeatureLayout) -> Any:
    def make_env(scenario: str | None, seed: int) -> gym.Env:
        env = SyntheticNavEnv(layout)
        env.action_space.seed(int(seed))
        return env

    return make_env


def synthetic_context(
    *, extra_groups: Iterable[str] = (), with_env: bool = True, seed: int = 0
) -> DetectionContext:
    """A :class:`DetectionContext` over :func:`synthetic_tree` (3 short episodes)."""
    layout = synthetic_layout(extra_groups)
    tree = synthetic_tree(layout, seed=seed)
    return DetectionContext.for_tree(
        tree, layout=layout, actions=EXPANDED_ACTIONS,
        make_env=_make_synthetic_env(layout) if with_env else None,
        n_episodes=3, seed=seed,
    )


# --------------------------------------------------------------------------- the checks
def _run_detector(
    obj: Any, context: DetectionContext, where: str = "the synthetic tree"
) -> Findings:
    label = _label(obj, "detector")
    before = context.tree.to_dict()
    try:
        findings = run_detector(obj, context)
    except PluginError as exc:
        raise PluginCheckError(f"{label} failed on {where}: {exc}") from exc
    except Exception as exc:
        raise PluginCheckError(f"{label} raised {type(exc).__name__} on {where}: {exc}") from exc
    if context.tree.to_dict() != before:
        raise PluginCheckError(f"{label} changed the tree; detect() must leave it as it is")
    return findings


def check_detector(obj: Any, *, context: DetectionContext | None = None) -> Findings:
    """Check ``obj`` against the :class:`~msviper_gym.fixes.contract.Detector` contract and run
    it.

    Checked: the members (``name``, ``description``, ``detect(context)``; ``requires``,
    ``needs_env``, ``options``, ``target_metric`` when present); that the name is not a
    built-in detector's; that ``detect`` returns ``Findings`` named after the detector, flags
    only live node ids, does not change the tree, gives JSON-serialisable findings and the same
    nodes when run twice on the same seeds.

    Returns the findings on the synthetic (or given) context.
    """
    _check_contract(obj, "detector")
    _check_name(obj, "detector")
    label = _label(obj, "detector")
    where = "the synthetic tree" if context is None else "the given context's tree"
    if context is None:
        context = synthetic_context(extra_groups=tuple(getattr(obj, "requires", ()) or ()))
    findings = _run_detector(obj, context, where)
    if findings.detector != obj.name:
        raise PluginCheckError(
            f"{label} returned Findings(detector={findings.detector!r}); expected its own name"
        )
    for f in findings.items:
        if not isinstance(f, Finding):
            raise PluginCheckError(f"{label} returned an item of type {type(f).__name__}")
    try:
        json.dumps(findings.to_dict())
    except (TypeError, ValueError) as exc:
        raise PluginCheckError(f"{label} returned findings that are not JSON-ready: {exc}") from exc
    again = _run_detector(obj, context, where)
    if again.nodes != findings.nodes:
        raise PluginCheckError(
            f"{label} is not deterministic: flagged {list(findings.nodes)} then "
            f"{list(again.nodes)} on the same tree and seeds"
        )
    return findings


def check_modifier(
    obj: Any,
    *,
    detector: Any = None,
    context: DetectionContext | None = None,
) -> Modification:
    """Check ``obj`` against the :class:`~msviper_gym.fixes.contract.Modifier` contract and run
    it.

    The findings come from ``detector`` (an object or a registered name); by default from the
    registered detector of the same name, else a synthetic finding on every leaf. Checked: the
    members (``name``, ``description``, ``modify(tree, findings, context)``; ``options`` when
    present); that the name is not a built-in modifier's; that the detector flags at least one
    node, so that the modifier is exercised; that the modified copy is a valid tree with the
    same features and layout whose leaves use actions of the table, that the context's tree is
    untouched, that the notes are JSON-ready, and that with no findings nothing changes.

    When the detector flags nothing on the synthetic tree, pass ``context=`` a context over a
    tree where it does (see :func:`build_tree` and the module docstring).

    Returns the :class:`~msviper_gym.fixes.pipeline.Modification`.
    """
    _check_contract(obj, "modifier")
    _check_name(obj, "modifier")
    label = _label(obj, "modifier")
    if isinstance(detector, str):
        detector = plugin_registry().get_detector(detector)
    elif detector is None:
        try:
            detector = plugin_registry().get_detector(obj.name)
        except UnknownPluginError:
            detector = None
    if detector is not None:
        _check_contract(detector, "detector")
    where = "the synthetic tree" if context is None else "the given context's tree"
    if context is None:
        groups = tuple(getattr(detector, "requires", ()) or ()) if detector is not None else ()
        context = synthetic_context(extra_groups=groups)
    if detector is not None:
        findings = _run_detector(detector, context, where)
    else:
        leaves = np.flatnonzero(context.tree.is_leaf).tolist()
        findings = Findings("synthetic", [Finding(int(i), "every leaf") for i in leaves])
    if not findings.items:
        source = "no finding" if detector is None else _label(detector, "detector")
        raise PluginCheckError(
            f"{label} was not exercised: {source} flagged no node of "
            f"{where}, so there was nothing to modify. Give check_modifier a tree with nodes "
            "the detector flags: context=DetectionContext.for_tree(tree) with a tree from "
            "msviper_gym.testing.build_tree(synthetic_layout(), spec), or a detector= that "
            "flags nodes of the synthetic tree"
        )
    before = context.tree.to_dict()

    def run(f: Findings) -> Modification:
        try:
            return apply_modifier(obj, f, context, n_env_actions=context.actions.n)
        except PluginError as exc:
            raise PluginCheckError(f"{label} failed on {where}: {exc}") from exc
        except Exception as exc:
            raise PluginCheckError(
                f"{label} raised {type(exc).__name__} on {where}: {exc}"
            ) from exc

    change = run(findings)
    if context.tree.to_dict() != before:
        raise PluginCheckError(f"{label} changed the tree it was not given (context.tree)")
    try:
        json.dumps(change.notes)
    except (TypeError, ValueError) as exc:
        raise PluginCheckError(f"{label} returned notes that are not JSON-ready: {exc}") from exc
    empty = Findings(findings.detector, [], dict(findings.summary), dict(findings.data))
    idle = run(empty)
    if idle.n_plus:
        raise PluginCheckError(
            f"{label} changed nodes {list(idle.diff.nodes)} although no node was flagged"
        )
    return change
