"""Verification: prove what a tree does over whole regions of states, find counterexamples,
repair them.

A spec file (TOML, :mod:`msviper_gym.verify.spec`) states properties over named features
("in the nearest front cells, never drive forward"); :func:`verify` decides each one exactly on
the tree's leaf boxes (:mod:`msviper_gym.verify.engine`), or with HiGHS where a property has
linear constraints across features (:mod:`msviper_gym.verify.milp`), and returns per property
``holds`` (a proof), ``violated`` (every violating leaf, each with the sub-box where it fails and
a checked witness observation) or ``unknown``:

>>> from msviper_gym.verify import load_spec, verify                     # doctest: +SKIP
>>> result = verify(tree, load_spec("specs/indoor-safety.toml"))       # doctest: +SKIP
>>> [(r.name, r.status, len(r.violating)) for r in result]             # doctest: +SKIP

Also here: robustness certificates of single states (:mod:`msviper_gym.verify.robustness`),
the ``verified-repair`` modifier (:mod:`msviper_gym.verify.repair`) and witness pictures
(:mod:`msviper_gym.verify.pictures`).
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

from msviper_gym.actions import EXPANDED_ACTIONS, ActionTable
from msviper_gym.verify.compile import CompiledSpec, compile_spec
from msviper_gym.verify.domain import Domain
from msviper_gym.verify.engine import (
    HOLDS,
    UNKNOWN,
    VIOLATED,
    LeafBoxes,
    PropertyResult,
    VerificationResult,
    Violation,
    verify_compiled,
)
from msviper_gym.verify.errors import RepairError, SpecError, VerifyError
from msviper_gym.verify.spec import Spec, load_spec, parse_spec

__all__ = [
    "HOLDS",
    "UNKNOWN",
    "VIOLATED",
    "CompiledSpec",
    "Domain",
    "LeafBoxes",
    "PropertyResult",
    "RepairError",
    "Spec",
    "SpecError",
    "VerificationResult",
    "VerifyError",
    "Violation",
    "compile_for_tree",
    "load_spec",
    "parse_spec",
    "verify",
]


def compile_for_tree(
    tree: Any, spec: Spec | str | Path, *, actions: ActionTable | None = None
) -> CompiledSpec:
    """Compile ``spec`` (a :class:`Spec` or a path) against ``tree``'s layout and actions
    (``actions``: the action table of its ids, default the expanded table)."""
    if not isinstance(spec, Spec):
        spec = load_spec(spec)
    return compile_spec(spec, tree.layout, actions or EXPANDED_ACTIONS, tree.action_names)


def verify(
    tree: Any,
    spec: Spec | CompiledSpec | str | Path,
    *,
    actions: ActionTable | None = None,
    max_witnesses: int | None = None,
    check_witnesses: bool = True,
) -> VerificationResult:
    """Decide every property of ``spec`` on ``tree`` (see the module docstring).

    Parameters
    ----------
    tree:
        A :class:`~msviper_gym.tree.DecisionTree` with a feature layout.
    spec:
        A spec, a compiled spec, or the path of a spec file.
    actions:
        The action table of the tree's action ids (default: the expanded table).
    max_witnesses:
        Most violations (with sub-box and witness) built per property; every violating leaf is
        listed either way.
    check_witnesses:
        Run the tree on every witness and raise if it does not reach its leaf (on by default).

    Raises
    ------
    SpecError
        A bad spec, or one that does not fit the tree (unknown feature, another layout ...).
    """
    compiled = spec if isinstance(spec, CompiledSpec) else compile_for_tree(
        tree, spec, actions=actions
    )
    return verify_compiled(
        tree, compiled, max_witnesses=max_witnesses, check_witnesses=check_witnesses
    )
