"""The property language: TOML files of claims about what a tree does over regions of states.

A spec file
-----------
.. code-block:: toml

    version = 1                       # required: the language version

    [layout]                          # optional: the layout the spec is written for
    n_features = 213
    grid = [3, 7, 10]                 # lags, rings, sectors of the "grid" group

    [[property]]
    name = "no-forward-into-near-obstacle"
    description = "an obstacle in the nearest front cells: never drive forward"
    never = ["forward"]
    [property.where]
    cells = { lags = [0], rings = [0], sectors = [4, 5], occupied = "any" }

    [[property]]
    name = "no-stop-on-a-free-path"
    never = ["stop"]
    [property.where]
    cells = { lags = [0], rings = [0, 1, 2, 3], sectors = [3, 4, 5, 6], occupied = "none" }
    goal_distance = "> 1"

Each ``[[property]]`` has a ``name`` (unique), an optional ``description``, a region
(``[property.where]``; no ``where`` means every valid observation) and exactly one claim:

``never = [ACTIONS]``
    No state of the region gets one of these actions.
``always = [ACTIONS]``
    Every state of the region gets one of these actions.
``same_as_previous = true``
    Every state of the region gets the action it already took: the tree's action equals the
    ``prev_action`` feature. With ``unchanged`` in the region ("nothing moved since lag 1") this is
    "the same action as at lag 1 when nothing moved".

``ACTIONS`` are action names of the tree (``"fwd+left"``), action ids, or named sets from the
action table (see :data:`ACTION_SETS`): ``forward`` (linear speed > 0), ``fast`` (full linear
speed), ``slow`` (0 < linear < full), ``stop`` (no linear and no angular speed), ``rotation``
(linear 0, angular ≠ 0: turning on the spot), ``left``/``right`` (angular > 0 / < 0),
``straight`` (angular 0), ``moving`` (anything but stop).

The region is a conjunction of

``FEATURE = BOUND``
    A bound on a named feature: a string ``"> 1"``, ``">= 0.5, < 2"`` (comma = and), ``"== 0"``,
    or a table ``{ gt = 1, le = 3 }`` (keys ``gt``, ``ge``, ``lt``, ``le``, ``eq``). Any feature
    name of the layout works, cells too (``"grid[l0,r0,s4]" = "== 1"``).
``cells = { group, lags, rings, sectors, occupied }`` (or a list of such tables)
    Grid cells chosen through the layout: ``group`` (default ``"grid"``) and ``lags``, ``rings``,
    ``sectors`` (an int, a list of ints, or omitted for all), and ``occupied`` = ``"all"`` (every
    chosen cell is 1), ``"none"`` (every chosen cell is 0, i.e. free) or ``"any"`` (at least one
    chosen cell is 1).
``unchanged = { group, lags, rings, sectors }``
    Nothing moved: each chosen cell has the same value at every chosen lag (``lags`` defaults to
    all lags of the group).
``linear = ["goal_angle + 0.5*goal_distance <= 1", ...]``
    Linear constraints across features (``<=``, ``<``, ``>=``, ``>``, ``==``; terms
    ``[+-] [NUMBER [*]] FEATURE`` and constants). Properties with linear constraints are decided
    by the linear-programming backend (:mod:`msviper_gym.verify.milp`).

Values are compared as the tree compares them: as float32 numbers (see
:mod:`msviper_gym.verify.domain`); coefficients and bounds are read as float64 numbers.

Errors
------
Every problem raises one :class:`~msviper_gym.verify.errors.SpecError` naming the file, the line,
the property and the key (``specs/x.toml:14: property 'p', key 'where.goal_distanse': unknown
feature 'goal_distanse'; ... Did you mean 'goal_distance'?``). :func:`load_spec` checks the
language; :func:`~msviper_gym.verify.compile.compile_spec` checks the spec against a tree's
layout and actions (unknown features, selectors outside the grid, empty regions, another layout).
"""

from __future__ import annotations

import math
import re
import sys
from collections.abc import Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from msviper_gym.errors import did_you_mean
from msviper_gym.verify.errors import SpecError

if sys.version_info >= (3, 11):  # pragma: no cover - version dependent
    import tomllib
else:  # pragma: no cover
    import tomli as tomllib

__all__ = [
    "ACTION_SETS",
    "SPEC_VERSION",
    "Bound",
    "CellSelection",
    "Claim",
    "LinearConstraint",
    "Property",
    "Spec",
    "Unchanged",
    "load_spec",
    "parse_spec",
]

SPEC_VERSION = 1

#: The named action sets and what they mean over an action's (linear, angular) fractions.
ACTION_SETS: dict[str, str] = {
    "forward": "linear > 0",
    "fast": "linear = the table's largest linear speed (> 0)",
    "slow": "0 < linear < the largest linear speed",
    "stop": "linear = 0 and angular = 0",
    "rotation": "linear = 0 and angular != 0",
    "left": "angular > 0",
    "right": "angular < 0",
    "straight": "angular = 0",
    "moving": "not stop",
}

CLAIMS = ("never", "always", "same_as_previous")
OCCUPIED = ("all", "none", "any")
OPS = ("<=", "<", ">=", ">", "==")
_BOUND_KEYS = {"gt": ">", "ge": ">=", "lt": "<", "le": "<=", "eq": "=="}
_PROPERTY_KEYS = ("name", "description", "where", *CLAIMS)
_TOP_KEYS = ("version", "layout", "property")
_LAYOUT_KEYS = ("n_features", "grid", "groups", "grid_group")
_CELL_KEYS = ("group", "lags", "rings", "sectors", "occupied")
_UNCHANGED_KEYS = ("group", "lags", "rings", "sectors")
_REGION_SPECIAL = ("cells", "unchanged", "linear")
MAX_PROPERTIES = 100_000


# --------------------------------------------------------------------------- the AST
@dataclass(frozen=True)
class Bound:
    """``feature OP value`` (OP one of ``>``, ``>=``, ``<``, ``<=``, ``==``)."""

    feature: str
    op: str
    value: float


@dataclass(frozen=True)
class CellSelection:
    """Grid cells chosen by (lag, ring, sector) selectors, and what they hold.

    ``None`` for a selector means every value; ``occupied`` is ``"all"``, ``"none"`` or
    ``"any"``.
    """

    group: str
    lags: tuple[int, ...] | None
    rings: tuple[int, ...] | None
    sectors: tuple[int, ...] | None
    occupied: str


@dataclass(frozen=True)
class Unchanged:
    """Each chosen (ring, sector) cell holds the same value at every chosen lag."""

    group: str
    lags: tuple[int, ...] | None
    rings: tuple[int, ...] | None
    sectors: tuple[int, ...] | None


@dataclass(frozen=True)
class LinearConstraint:
    """``sum(coef * feature) + constant OP rhs``, kept as ``terms``, ``op`` and ``rhs`` (the
    constant moved to the right-hand side)."""

    terms: tuple[tuple[str, float], ...]
    op: str
    rhs: float
    text: str


@dataclass(frozen=True)
class Claim:
    """``never``/``always`` a set of actions, or ``same_as_previous``."""

    kind: str
    actions: tuple[str | int, ...] = ()


@dataclass(frozen=True)
class Property:
    """One ``[[property]]``: a region (conjunction of its parts) and a claim."""

    name: str
    claim: Claim
    description: str = ""
    bounds: tuple[Bound, ...] = ()
    cells: tuple[CellSelection, ...] = ()
    unchanged: tuple[Unchanged, ...] = ()
    linear: tuple[LinearConstraint, ...] = ()
    index: int = 0
    line: int | None = None
    key_lines: Mapping[str, int] = field(default_factory=dict, compare=False, repr=False)

    def error(self, message: str, key: str | None = None, source: str | None = None) -> SpecError:
        """A :class:`SpecError` about this property (at the line of ``key`` when known)."""
        line = self.key_lines.get(key, self.line) if key is not None else self.line
        return SpecError(message, source=source, line=line, property=self.name, key=key)


@dataclass(frozen=True)
class Spec:
    """A parsed property file."""

    properties: tuple[Property, ...]
    version: int = SPEC_VERSION
    layout: Mapping[str, Any] = field(default_factory=dict)
    source: str | None = None

    @property
    def names(self) -> tuple[str, ...]:
        """The property names, in file order."""
        return tuple(p.name for p in self.properties)

    def __len__(self) -> int:
        return len(self.properties)


# --------------------------------------------------------------------------- line finding
class _Lines:
    """Where the ``[[property]]`` blocks and their keys are in the text (for error lines)."""

    _HEADER = re.compile(r"^\s*\[\[?\s*([A-Za-z0-9_.\"' -]+?)\s*\]\]?\s*(#.*)?$")

    def __init__(self, text: str) -> None:
        self.lines = text.splitlines()
        self.blocks: list[tuple[int, int]] = []  # (first line, end line) of each [[property]]
        starts = [
            i for i, ln in enumerate(self.lines) if re.match(r"^\s*\[\[\s*property\s*\]\]", ln)
        ]
        for k, s in enumerate(starts):
            end = len(self.lines)
            for j in range(s + 1, len(self.lines)):
                m = self._HEADER.match(self.lines[j])
                if m and not m.group(1).strip().startswith("property."):
                    end = j
                    break
                if j in starts[k + 1 :]:
                    end = j
                    break
            self.blocks.append((s, end))

    def property_line(self, index: int) -> int | None:
        if index < len(self.blocks):
            return self.blocks[index][0] + 1
        return None

    def key_line(self, index: int | None, key: str) -> int | None:
        """First line (1-based) in the block (or the whole file) that sets ``key``'s last part."""
        last = key.split(".")[-1]
        span = self.blocks[index] if index is not None and index < len(self.blocks) else None
        lo, hi = span if span else (0, len(self.lines))
        pat = re.compile(rf"(^|[\s{{,])[\"']?{re.escape(last)}[\"']?\s*=")
        head = re.compile(rf"^\s*\[\s*property\.{re.escape(last)}\s*\]")
        for i in range(lo, hi):
            text = self.lines[i].split("#", 1)[0] if "#" in self.lines[i] else self.lines[i]
            if pat.search(text) or head.match(text):
                return i + 1
        return span[0] + 1 if span else None


# --------------------------------------------------------------------------- parsing
def load_spec(path: str | Path) -> Spec:
    """Read and validate the property file at ``path`` (see the module docstring).

    Raises
    ------
    SpecError
        The file is missing, is not TOML, or breaks the language (the message names the line).
    """
    p = Path(path)
    if not p.exists():
        raise SpecError(f"no such spec file: {path}")
    if p.is_dir():
        raise SpecError(f"{path} is a folder, not a spec file (expected a .toml file)")
    try:
        text = p.read_text(encoding="utf-8")
    except (OSError, UnicodeDecodeError) as exc:
        raise SpecError(f"cannot read {path}: {exc}") from exc
    return parse_spec(text, source=str(path))


def parse_spec(text: str, *, source: str | None = None) -> Spec:
    """Parse and validate spec TOML ``text``; ``source`` names it in errors."""
    try:
        data = tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        m = re.search(r"line (\d+)", str(exc))
        raise SpecError(
            f"not valid TOML: {exc}", source=source, line=int(m.group(1)) if m else None
        ) from None
    lines = _Lines(text)

    def err(message: str, key: str | None = None, index: int | None = None,
            name: str | None = None) -> SpecError:
        line = lines.key_line(index, key) if key is not None else lines.property_line(index or 0)
        return SpecError(message, source=source, line=line, property=name, key=key)

    for key in data:
        if key not in _TOP_KEYS:
            raise err(
                f"unknown top-level key {key!r}; expected {list(_TOP_KEYS)}."
                + did_you_mean(key, _TOP_KEYS), key,
            )
    if "version" not in data:
        raise SpecError(
            f"missing 'version'; start the file with 'version = {SPEC_VERSION}'", source=source,
            line=1,
        )
    version = data["version"]
    if isinstance(version, bool) or version != SPEC_VERSION:
        raise err(
            f"unsupported spec version {version!r}; this msviper-gym reads version "
            f"{SPEC_VERSION}", "version",
        )
    layout = data.get("layout", {})
    if not isinstance(layout, dict):
        raise err(f"'layout' must be a table, got {_type(layout)}", "layout")
    for key, value in layout.items():
        if key not in _LAYOUT_KEYS:
            raise err(
                f"unknown key {key!r} in [layout]; expected {list(_LAYOUT_KEYS)}."
                + did_you_mean(key, _LAYOUT_KEYS), f"layout.{key}",
            )
        if key == "n_features" and not _is_int(value, low=1):
            raise err(f"layout.n_features must be an int >= 1, got {value!r}", "n_features")
        if key == "grid" and not (
            isinstance(value, list) and len(value) == 3 and all(_is_int(v, low=0) for v in value)
        ):
            raise err(f"layout.grid must be [lags, rings, sectors], got {value!r}", "grid")
        if key == "groups" and not (
            isinstance(value, list) and all(isinstance(g, str) for g in value)
        ):
            raise err(f"layout.groups must be a list of group names, got {value!r}", "groups")
        if key == "grid_group" and not isinstance(value, str):
            raise err(f"layout.grid_group must be a group name, got {value!r}", "grid_group")
    raw = data.get("property", [])
    if not isinstance(raw, list) or not all(isinstance(p, dict) for p in raw):
        raise err("'property' must be an array of tables: write each one as [[property]]",
                  "property")
    if not raw:
        raise SpecError(
            "the spec has no properties; add at least one [[property]] table", source=source
        )
    if len(raw) > MAX_PROPERTIES:
        raise SpecError(f"the spec has {len(raw)} properties; at most {MAX_PROPERTIES}",
                        source=source)
    props: list[Property] = []
    seen: dict[str, int] = {}
    for i, entry in enumerate(raw):
        prop = _property(entry, i, err, lines)
        if prop.name in seen:
            raise err(
                f"duplicate property name (property #{seen[prop.name] + 1} has it too); names "
                "must be unique", "name", i, prop.name,
            )
        seen[prop.name] = i
        props.append(prop)
    return Spec(tuple(props), SPEC_VERSION, dict(layout), source)


def _type(value: Any) -> str:
    return {dict: "a table", list: "an array", str: "a string", bool: "a boolean"}.get(
        type(value), type(value).__name__
    )


def _is_int(value: Any, low: int | None = None) -> bool:
    return (
        isinstance(value, int)
        and not isinstance(value, bool)
        and (low is None or value >= low)
    )


def _property(entry: dict[str, Any], i: int, err: Any, lines: _Lines) -> Property:
    name = entry.get("name")
    if not isinstance(name, str) or not name.strip():
        raise err(
            f"property #{i + 1} needs a 'name' (a non-empty string), got {name!r}", "name", i
        )
    name = name.strip()

    def fail(message: str, key: str) -> SpecError:
        return err(message, key, i, name)

    for key in entry:
        if key not in _PROPERTY_KEYS:
            raise fail(
                f"unknown key {key!r}; a property has {list(_PROPERTY_KEYS)}."
                + did_you_mean(key, _PROPERTY_KEYS), key,
            )
    description = entry.get("description", "")
    if not isinstance(description, str):
        raise fail(f"'description' must be a string, got {_type(description)}", "description")
    claims = [c for c in CLAIMS if c in entry]
    if len(claims) != 1:
        raise fail(
            "a property makes exactly one claim: one of never = [...], always = [...], "
            f"same_as_previous = true; got {claims or 'none'}", claims[1] if claims else "name",
        )
    kind = claims[0]
    value = entry[kind]
    if kind == "same_as_previous":
        if value is not True:
            raise fail(f"same_as_previous must be true, got {value!r}", kind)
        claim = Claim(kind)
    else:
        if isinstance(value, (str, int)) and not isinstance(value, bool):
            value = [value]
        if not isinstance(value, list) or not value or not all(
            isinstance(a, str) or _is_int(a, low=0) for a in value
        ):
            raise fail(
                f"{kind} must be a non-empty list of action names, ids or sets "
                f"({sorted(ACTION_SETS)}), got {value!r}", kind,
            )
        claim = Claim(kind, tuple(value))
    where = entry.get("where", {})
    if not isinstance(where, dict):
        raise fail(f"'where' must be a table ([property.where]), got {_type(where)}", "where")
    bounds: list[Bound] = []
    cells: list[CellSelection] = []
    unchanged: list[Unchanged] = []
    linear: list[LinearConstraint] = []
    for key, val in where.items():
        k = f"where.{key}"
        if key == "cells":
            items = val if isinstance(val, list) else [val]
            for item in items:
                cells.append(_cells(item, lambda m, k=k: fail(m, k)))
        elif key == "unchanged":
            items = val if isinstance(val, list) else [val]
            for item in items:
                unchanged.append(_unchanged(item, lambda m, k=k: fail(m, k)))
        elif key == "linear":
            items = val if isinstance(val, list) else [val]
            for item in items:
                if not isinstance(item, str):
                    raise fail(f"linear constraints are strings like 'a + 0.5*b <= 1', got "
                               f"{item!r}", k)
                linear.append(parse_linear(item, lambda m, k=k: fail(m, k)))
        else:
            bounds.extend(_bounds(key, val, lambda m, k=k: fail(m, k)))
    key_lines: dict[str, int] = {}
    for key in (*entry, *(f"where.{k}" for k in where)):
        line = lines.key_line(i, key)
        if line is not None:
            key_lines[key] = line
    return Property(
        name=name, claim=claim, description=description, bounds=tuple(bounds),
        cells=tuple(cells), unchanged=tuple(unchanged), linear=tuple(linear), index=i,
        line=lines.property_line(i), key_lines=key_lines,
    )


def _selector(value: Any, what: str, fail: Any) -> tuple[int, ...] | None:
    if value is None:
        return None
    if _is_int(value, low=0):
        return (int(value),)
    if isinstance(value, list) and value and all(_is_int(v, low=0) for v in value):
        return tuple(sorted(set(int(v) for v in value)))
    raise fail(f"{what} must be an int >= 0 or a non-empty list of them, got {value!r}")


def _cells(item: Any, fail: Any) -> CellSelection:
    if not isinstance(item, dict):
        raise fail(f"cells must be a table like {{ rings = [0], sectors = [4, 5], occupied = "
                   f"\"any\" }}, got {_type(item)}")
    for key in item:
        if key not in _CELL_KEYS:
            raise fail(f"unknown key {key!r} in cells; expected {list(_CELL_KEYS)}."
                       + did_you_mean(key, _CELL_KEYS))
    occupied = item.get("occupied")
    if occupied not in OCCUPIED:
        hint = did_you_mean(str(occupied), OCCUPIED) if isinstance(occupied, str) else ""
        raise fail(f"cells need occupied = one of {list(OCCUPIED)}, got {occupied!r}.{hint}")
    group = item.get("group", "grid")
    if not isinstance(group, str):
        raise fail(f"cells.group must be a group name, got {group!r}")
    return CellSelection(
        group,
        _selector(item.get("lags"), "lags", fail),
        _selector(item.get("rings"), "rings", fail),
        _selector(item.get("sectors"), "sectors", fail),
        occupied,
    )


def _unchanged(item: Any, fail: Any) -> Unchanged:
    if item is True:
        item = {}
    if not isinstance(item, dict):
        raise fail(f"unchanged must be true or a table like {{ lags = [0, 1] }}, got "
                   f"{_type(item)}")
    for key in item:
        if key not in _UNCHANGED_KEYS:
            raise fail(f"unknown key {key!r} in unchanged; expected {list(_UNCHANGED_KEYS)}."
                       + did_you_mean(key, _UNCHANGED_KEYS))
    group = item.get("group", "grid")
    if not isinstance(group, str):
        raise fail(f"unchanged.group must be a group name, got {group!r}")
    lags = _selector(item.get("lags"), "lags", fail)
    if lags is not None and len(lags) < 2:
        raise fail(f"unchanged needs at least two lags to compare, got lags = {list(lags)}")
    return Unchanged(
        group, lags, _selector(item.get("rings"), "rings", fail),
        _selector(item.get("sectors"), "sectors", fail),
    )


def _number(value: Any, what: str, fail: Any) -> float:
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        raise fail(f"{what} must be a number, got {value!r}")
    v = float(value)
    if math.isnan(v):
        raise fail(f"{what} must be a number, got NaN")
    return v


_BOUND_RE = re.compile(r"^\s*(<=|>=|==|<|>|=)\s*([-+]?(?:\d+\.?\d*|\.\d+)(?:[eE][-+]?\d+)?|[-+]?inf)\s*$")


def _bounds(feature: str, value: Any, fail: Any) -> list[Bound]:
    out: list[Bound] = []
    if isinstance(value, str):
        parts = [p for p in value.split(",")]
        for part in parts:
            m = _BOUND_RE.match(part)
            if m is None:
                raise fail(
                    f"cannot read the bound {value!r} on {feature!r}; write e.g. \"> 1\", "
                    "\">= 0.5, < 2\" or a table { gt = 1 }"
                )
            op = "==" if m.group(1) == "=" else m.group(1)
            out.append(Bound(feature, op, float(m.group(2))))
    elif isinstance(value, dict):
        if not value:
            raise fail(f"the bound table on {feature!r} is empty; use keys {list(_BOUND_KEYS)}")
        for key, v in value.items():
            if key not in _BOUND_KEYS:
                raise fail(f"unknown bound {key!r} on {feature!r}; expected {list(_BOUND_KEYS)}."
                           + did_you_mean(key, _BOUND_KEYS))
            out.append(Bound(feature, _BOUND_KEYS[key], _number(v, f"{feature}.{key}", fail)))
    elif isinstance(value, (int, float)) and not isinstance(value, bool):
        out.append(Bound(feature, "==", _number(value, feature, fail)))
    else:
        raise fail(
            f"a bound on {feature!r} is a string like \"> 1\" or a table {{ gt = 1 }}, got "
            f"{_type(value)}"
        )
    for b in out:
        if b.op == "==" and math.isinf(b.value):
            raise fail(f"{feature} == {b.value} admits no value")
    return out


# --------------------------------------------------------------------------- linear
_TOKEN = re.compile(
    r"\s*(?:(?P<num>(?:\d+\.?\d*|\.\d+)(?:[eE][-+]?\d+)?)|(?P<op><=|>=|==|<|>)"
    r"|(?P<sign>[-+])|(?P<star>\*)|(?P<name>[A-Za-z_][A-Za-z0-9_]*(?:\[[^\]]*\])?))"
)


def parse_linear(text: str, fail: Any = None) -> LinearConstraint:
    """Parse ``"a + 0.5*b - 2 <= 1"`` into a :class:`LinearConstraint`.

    A term is ``[+-] [NUMBER [*]] NAME`` or a constant ``[+-] NUMBER``; names are feature names
    (``goal_angle``, ``grid[l0,r0,s4]``); a name may repeat (its coefficients add up). Exactly
    one comparison; terms may stand on both sides.
    """
    def bad(message: str) -> SpecError:
        msg = f"cannot read the linear constraint {text!r}: {message}"
        return fail(msg) if fail is not None else SpecError(msg)

    pos = 0
    tokens: list[tuple[str, str]] = []
    while pos < len(text):
        if text[pos:].strip() == "":
            break
        m = _TOKEN.match(text, pos)
        if m is None or m.end() == pos:
            raise bad(f"unexpected {text[pos:].strip()[:12]!r}")
        kind = m.lastgroup or ""
        tokens.append((kind, m.group(kind)))
        pos = m.end()
    ops = [t for t in tokens if t[0] == "op"]
    if len(ops) != 1:
        raise bad(f"expected exactly one of {list(OPS)}, found {len(ops)}")
    coefs: dict[str, float] = {}
    const = 0.0
    side = 1.0
    k = 0
    n_terms = 0
    while k < len(tokens):
        kind, tok = tokens[k]
        if kind == "op":
            side = -1.0
            k += 1
            continue
        sign = 1.0
        while k < len(tokens) and tokens[k][0] == "sign":
            sign *= -1.0 if tokens[k][1] == "-" else 1.0
            k += 1
        if k >= len(tokens):
            raise bad("it ends with a sign")
        kind, tok = tokens[k]
        if kind == "num":
            value = float(tok)
            k += 1
            if k < len(tokens) and tokens[k][0] == "star":
                k += 1
            if k < len(tokens) and tokens[k][0] == "name":
                coefs[tokens[k][1]] = coefs.get(tokens[k][1], 0.0) + side * sign * value
                k += 1
            else:
                const += side * sign * value
        elif kind == "name":
            coefs[tok] = coefs.get(tok, 0.0) + side * sign
            k += 1
        else:
            raise bad(f"unexpected {tok!r}")
        n_terms += 1
        if k < len(tokens) and tokens[k][0] not in ("sign", "op"):
            raise bad(f"expected + or - between terms, got {tokens[k][1]!r}")
    terms = tuple((n, c) for n, c in coefs.items() if c != 0.0)
    if not terms:
        raise bad("it names no feature")
    return LinearConstraint(terms, ops[0][1], -const, text.strip())
