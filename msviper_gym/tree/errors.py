"""Errors raised by :mod:`msviper_gym.tree`.

All of them derive from :class:`TreeError`, itself a :class:`msviper_gym.errors.MsviperError`,
and also from the matching built-in exception, so that plain ``except ValueError`` keeps working.
Messages say what was received, what was expected, and which node (where one is involved).
"""

from __future__ import annotations

from msviper_gym.errors import MsviperError

__all__ = [
    "InvalidNodeError",
    "TreeEditError",
    "TreeError",
    "TreeFormatError",
    "TreeInputError",
    "TreeStructureError",
]


class TreeError(MsviperError):
    """Base class of every error raised by the tree package."""


class TreeStructureError(TreeError, ValueError):
    """An in-memory tree breaks a structural rule (see :meth:`DecisionTree.validate`)."""


class TreeFormatError(TreeError, ValueError):
    """A tree file or dictionary cannot be loaded: it is malformed, of an unsupported version, or
    describes an invalid tree. This is the only error :func:`~msviper_gym.tree.load_tree` raises
    for bad content (missing files still raise :class:`OSError`)."""


class TreeEditError(TreeError, ValueError):
    """An edit was refused: wrong kind of node, value out of range, or a log that cannot be
    replayed. The tree is left unchanged."""


class InvalidNodeError(TreeEditError, IndexError):
    """A node id is not an integer, is out of range, or names a detached node."""


class TreeInputError(TreeError, ValueError, TypeError):
    """Observations or an estimator handed to the tree are of the wrong shape, type or value.

    It is both a :class:`ValueError` and a :class:`TypeError` because it reports either kind of
    mistake (a wrong estimator type, a wrong observation width, a NaN in an observation).
    """
