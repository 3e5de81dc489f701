"""Write report directories: Markdown tables, JSON and CSV data, plots, trajectory images, trees.

The building blocks of the reports that ``msviper demo`` and ``msviper experiment`` write. Each
function does one thing and takes plain data (dicts, lists, arrays), so a report can be rebuilt
from the JSON it saved:

* text: :func:`fmt`, :func:`fmt_mean_std`, :func:`fmt_interval`, :func:`fmt_summary`, :func:`markdown_table`
  (``None`` and NaN cells read ``n/a`` everywhere);
* the report folder: :func:`prepare_output_dir`;
* data files: :func:`to_jsonable`, :func:`write_json`, :func:`write_csv`, :func:`write_text`,
  :func:`write_gzip_text`;
* trees: :func:`write_tree_files` (text, Graphviz DOT and JSON of a
  :class:`~msviper_gym.tree.DecisionTree`);
* plots (matplotlib, drawn on an Agg canvas, never through ``pyplot``):
  :func:`plot_learning_curves` (tree size and reward against samples, from a distiller's
  ``history_``, one or several seeds per method); :func:`plot_interval_curves` (curves with
  95% bands and horizontal reference lines, e.g. reward against capacity);
  :func:`plot_tree_top` (the top levels of a tree, splits and actions, as a picture);
* trajectories: :func:`record_trajectory` runs one episode and keeps the robot's path, the
  pedestrians' tracks and a few rendered frames; :func:`plot_trajectory` draws one policy's
  episode (the env's own ``rgb_array`` frame as background, the path on top, a strip of frames
  below); :func:`plot_trajectories` puts several policies' paths over one background.

The trajectory functions need an env that renders ``rgb_array`` frames and exposes a world
snapshot (:func:`msviper_gym.rollouts.world_snapshot`): its own ``env.unwrapped.world_snapshot()``
(``MSViper/FindFollow-v0`` names the person the robot follows, whose path is drawn dashed red;
``MSViper/Terrain-v0`` gives its frames' extent and its ground heights, drawn as contours), else
``env.unwrapped.world`` with ``robot``, ``goal``, ``room`` and ``ped_pos``, as
``MSViper/Indoor-v0`` has. Per-step ``info`` values (``record_trajectory(info_keys=...)``, e.g.
V_b) are drawn along the paths by ``plot_trajectories(series=...)``.
"""

from __future__ import annotations

import csv
import math
import os
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from msviper_gym import _jsonio
from msviper_gym._jsonio import to_jsonable
from msviper_gym.errors import MsviperError

__all__ = [
    "POLICY_COLORS",
    "ReportError",
    "Trajectory",
    "display_path",
    "fmt",
    "fmt_interval",
    "fmt_mean_std",
    "fmt_summary",
    "frame_extent",
    "markdown_table",
    "plot_interval_curves",
    "plot_learning_curves",
    "plot_trajectories",
    "plot_trajectory",
    "plot_tree_top",
    "prepare_output_dir",
    "record_trajectory",
    "to_jsonable",
    "tree_top_layout",
    "write_csv",
    "write_gzip_text",
    "write_json",
    "write_text",
    "write_tree_files",
]

#: Line colour of each policy in every plot (other names cycle through ``_EXTRA_COLORS``).
POLICY_COLORS: dict[str, str] = {
    "expert": "#222222",
    "expert nn": "#222222",
    "ssviper": "#d95f02",
    "msviper": "#7570b3",
    "bc": "#e7298a",
    "viper": "#1b9e77",
}
_EXTRA_COLORS = ("#66a61e", "#e6ab02", "#a6761d", "#1f78b4", "#b2182b")
_OUTCOME_MARKERS = {
    "success": ("*", "#1a9850"),
    "collision": ("X", "#d73027"),
    "timeout": ("s", "#636363"),
    "cut": ("D", "#636363"),
}


class ReportError(MsviperError, ValueError):
    """Data a report function cannot use (an empty table, an env without a world snapshot)."""


# ---------------------------------------------------------------------------- text
def fmt(value: Any, kind: str = "float", digits: int = 3) -> str:
    """Format one table cell: ``"float"`` (``digits`` decimals), ``"percent"`` (a rate in
    [0, 1] as ``"42.0%"``), ``"int"`` (rounded) or ``"text"``; ``None`` and NaN read ``"n/a"``."""
    if value is None:
        return "n/a"
    if kind == "text":
        return str(value)
    number = float(value)
    if math.isnan(number):
        return "n/a"
    if kind == "percent":
        return f"{100.0 * number:.{max(0, digits - 2)}f}%"
    if kind == "int":
        return f"{round(number):d}"
    if kind == "float":
        return f"{number:.{digits}f}"
    raise ReportError(f"unknown cell kind {kind!r}; expected float, percent, int or text")


def fmt_mean_std(values: Sequence[Any], kind: str = "float", digits: int = 3) -> str:
    """``"mean ± std"`` of ``values`` (sample standard deviation, ddof=1), ``None`` values left
    out; a single value prints alone, no values print ``"n/a"``."""
    known = [float(v) for v in values if v is not None and not math.isnan(float(v))]
    if not known:
        return "n/a"
    mean = float(np.mean(known))
    if len(known) == 1:
        return fmt(mean, kind, digits)
    std = float(np.std(known, ddof=1))
    if kind == "int":
        return f"{mean:.0f} ± {std:.0f}"
    return f"{fmt(mean, kind, digits)} ± {fmt(std, kind, digits)}"


def fmt_interval(
    mean: Any, lo: Any, hi: Any, kind: str = "float", digits: int = 3
) -> str:
    """``"mean [lo, hi]"`` (an interval around a mean), in :func:`fmt`'s ``kind``; without
    bounds the mean alone, without a mean ``"n/a"``."""
    if mean is None:
        return "n/a"
    if lo is None or hi is None:
        return fmt(mean, kind, digits)
    return f"{fmt(mean, kind, digits)} [{fmt(lo, kind, digits)}, {fmt(hi, kind, digits)}]"


def fmt_summary(summary: Mapping[str, Any], kind: str = "float", digits: int = 3) -> str:
    """``"mean ± std"`` of a summary already computed (``mean``, ``std``, ``n``), in the style of
    :func:`fmt_mean_std`: one value prints alone, no value (``mean`` ``None``) prints ``"n/a"``."""
    mean = summary.get("mean")
    if mean is None:
        return "n/a"
    if int(summary.get("n") or 0) < 2:
        return fmt(mean, kind, digits)
    std = summary["std"]
    if kind == "int":
        return f"{float(mean):.0f} ± {float(std):.0f}"
    return f"{fmt(mean, kind, digits)} ± {fmt(std, kind, digits)}"


def _cell(value: Any) -> str:
    return str(value).replace("|", "\\|").replace("\n", " ")


def markdown_table(
    headers: Sequence[str], rows: Sequence[Sequence[Any]], *, align: Sequence[str] | None = None
) -> str:
    """A GitHub-flavoured Markdown table; ``align`` holds ``"l"``, ``"r"`` or ``"c"`` per column
    (default: the first column left, the others right)."""
    if not headers:
        raise ReportError("a table needs at least one column")
    n = len(headers)
    for k, row in enumerate(rows):
        if len(row) != n:
            raise ReportError(f"row {k} has {len(row)} cells; the table has {n} columns")
    align = list(align) if align is not None else ["l", *["r"] * (n - 1)]
    rules = {"l": ":---", "r": "---:", "c": ":---:"}
    try:
        rule = [rules[a] for a in align]
    except KeyError as exc:
        raise ReportError(f"unknown alignment {exc.args[0]!r}; expected 'l', 'r' or 'c'") from None
    lines = [
        "| " + " | ".join(_cell(h) for h in headers) + " |",
        "| " + " | ".join(rule) + " |",
    ]
    lines += ["| " + " | ".join(_cell(c) for c in row) + " |" for row in rows]
    return "\n".join(lines) + "\n"


# ---------------------------------------------------------------------------- data files
def prepare_output_dir(
    out: str | os.PathLike[str] | None,
    *,
    prefix: str = "report",
    overwrite: bool = False,
    written: Sequence[str] = (),
) -> Path:
    """Create and return the report folder: ``out``, or ``reports/<prefix>-<timestamp>`` when
    ``None``. An existing non-empty folder is refused (a report never overwrites another)
    unless ``overwrite``: then the files the report writes (``written``: file names, and
    folder names ending in ``/`` whose files are removed) are deleted first and everything else
    is kept. The folder is checked writable before any work is done."""
    from datetime import datetime

    if out is None:
        stamp = datetime.now().strftime("%Y%m%d-%H%M%S")
        path = Path("reports") / f"{prefix}-{stamp}"
        k = 1
        while path.exists():
            path = Path("reports") / f"{prefix}-{stamp}-{k}"
            k += 1
    else:
        path = Path(out)
    if path.exists() and not path.is_dir():
        raise ReportError(f"output folder {str(path)!r} is a file; expected a directory (--out)")
    if path.exists() and any(path.iterdir()):
        if not overwrite:
            raise ReportError(
                f"output folder {str(path)!r} exists and is not empty; choose a new --out or "
                "remove it" + (" (or pass --overwrite to replace the report in it)"
                               if written else "")
            )
        for name in written:
            target = path / name.rstrip("/")
            if name.endswith("/"):
                if target.is_dir():
                    for f in target.iterdir():
                        if f.is_file():
                            f.unlink()
            else:
                target.unlink(missing_ok=True)
    try:
        path.mkdir(parents=True, exist_ok=True)
        probe = path / ".write-test"
        probe.write_text("", encoding="utf-8")
        probe.unlink()
    except OSError as exc:
        raise ReportError(
            f"cannot write the report to {str(path)!r}: {exc.strerror or exc}"
        ) from exc
    return path


def display_path(path: str | os.PathLike[str]) -> str:
    """``path`` as a report shows it: relative to the working directory when it lies inside
    it (so a committed report names ``experts/indoor/expert.zip``, not this machine's folders),
    else as given."""
    try:
        return Path(path).resolve().relative_to(Path.cwd().resolve()).as_posix()
    except (OSError, ValueError):
        return os.fspath(path)


def write_json(path: str | os.PathLike[str], data: Any, *, indent: int | None = 2) -> Path:
    """Write ``data`` (through :func:`to_jsonable`) as strict JSON (indented, or compact with
    ``indent=None``), atomically; return the path (:func:`msviper_gym._jsonio.write_json`)."""
    return _jsonio.write_json(path, data, indent=indent)


def write_text(path: str | os.PathLike[str], text: str) -> Path:
    """Write ``text`` (UTF-8), creating the folder; return the path."""
    target = Path(path)
    target.parent.mkdir(parents=True, exist_ok=True)
    target.write_text(text, encoding="utf-8")
    return target


def write_gzip_text(path: str | os.PathLike[str], text: str) -> Path:
    """Write ``text`` (UTF-8) gzip-compressed with a fixed timestamp, so that reruns give the
    same bytes; return the path."""
    import gzip

    target = Path(path)
    target.parent.mkdir(parents=True, exist_ok=True)
    with open(target, "wb") as raw, gzip.GzipFile(filename="", mode="wb", fileobj=raw,
                                                  mtime=0) as fh:
        fh.write(text.encode("utf-8"))
    return target


def write_csv(
    path: str | os.PathLike[str], headers: Sequence[str], rows: Sequence[Sequence[Any]]
) -> Path:
    """Write a CSV file with a header row; ``None`` cells are left empty."""
    target = Path(path)
    target.parent.mkdir(parents=True, exist_ok=True)
    with target.open("w", newline="", encoding="utf-8") as handle:
        writer = csv.writer(handle)
        writer.writerow(headers)
        for row in rows:
            writer.writerow(["" if v is None else to_jsonable(v) for v in row])
    return target


def write_tree_files(
    tree: Any, directory: str | os.PathLike[str], stem: str, *, decimals: int = 3
) -> dict[str, Path]:
    """Write ``tree`` as ``<stem>.txt`` (:func:`~msviper_gym.tree.export.export_text`, with
    sample counts), ``<stem>.dot`` (:func:`~msviper_gym.tree.export.export_graphviz`) and
    ``<stem>.json`` (:meth:`DecisionTree.save`, loadable with ``DecisionTree.load``)."""
    from msviper_gym.tree.export import export_graphviz, export_text

    folder = Path(directory)
    folder.mkdir(parents=True, exist_ok=True)
    paths = {
        "text": write_text(
            folder / f"{stem}.txt", export_text(tree, decimals=decimals, show_samples=True)
        ),
        "dot": write_text(
            folder / f"{stem}.dot", export_graphviz(tree, decimals=decimals, graph_name=stem)
        ),
        "json": folder / f"{stem}.json",
    }
    tree.save(paths["json"])
    return paths


# ---------------------------------------------------------------------------- plots
def _color(name: str, k: int) -> str:
    """The colour of policy ``name`` (any case), else the ``k``-th spare colour."""
    return POLICY_COLORS.get(name.lower(), _EXTRA_COLORS[k % len(_EXTRA_COLORS)])


def _new_figure(width: float, height: float) -> Any:
    from matplotlib.figure import Figure

    return Figure(figsize=(width, height), dpi=100, layout="constrained")


def _stage_changes(history: Sequence[Mapping[str, Any]]) -> list[tuple[int, Any]]:
    """``(iteration index, scenario)`` of the first iteration of every stage."""
    out: list[tuple[int, Any]] = []
    for k, row in enumerate(history):
        if not out or row.get("scenario") != out[-1][1]:
            out.append((k, row.get("scenario")))
    return out


def plot_learning_curves(
    runs: Mapping[str, Sequence[Sequence[Mapping[str, Any]]]],
    path: str | os.PathLike[str],
    *,
    selected: Mapping[str, Sequence[int]] | None = None,
    title: str | None = None,
) -> Path:
    """Plot tree size (nodes) and candidate reward/ts against the total samples in D.

    ``runs`` maps a method name to its histories (``Distiller.history_``), one per seed; rows
    need ``samples``, ``nodes`` and ``reward_per_timestep``. One history is drawn as a line;
    several as their mean with a ±1 std band, iteration by iteration (x: mean samples).
    ``selected`` marks each history's chosen iteration (``best_index_``). Stages of a
    multi-scenario run are shown by dotted lines where a new scenario starts.
    """
    if not runs or not any(runs.values()):
        raise ReportError("plot_learning_curves needs at least one history")
    fig = _new_figure(8.0, 6.4)
    ax_nodes, ax_reward = fig.subplots(2, 1, sharex=True)
    star_label = "selected tree"
    for k, (name, histories) in enumerate(runs.items()):
        histories = [h for h in histories if h]
        if not histories:
            continue
        color = _color(name, k)
        length = min(len(h) for h in histories)
        samples = np.array([[row["samples"] for row in h[:length]] for h in histories], float)
        x = samples.mean(axis=0)
        for ax, key in ((ax_nodes, "nodes"), (ax_reward, "reward_per_timestep")):
            y = np.array(
                [
                    [np.nan if row.get(key) is None else row[key] for row in h[:length]]
                    for h in histories
                ],
                dtype=float,
            )
            mean = np.nanmean(y, axis=0)
            label = name if len(histories) == 1 else f"{name} (mean ± std, {len(histories)} seeds)"
            ax.plot(x, mean, "-o", color=color, markersize=3.5, linewidth=1.6, label=label)
            if len(histories) > 1:
                std = np.nanstd(y, axis=0, ddof=1)
                ax.fill_between(x, mean - std, mean + std, color=color, alpha=0.18, linewidth=0)
            for s, history in enumerate(histories):
                best = (selected or {}).get(name, [])
                if s < len(best) and 0 <= best[s] < len(history):
                    row = history[best[s]]
                    if row.get(key) is not None:
                        label = star_label if key == "nodes" else None
                        ax.plot(
                            row["samples"],
                            row[key],
                            marker="*",
                            markersize=13,
                            color=color,
                            markeredgecolor="white",
                            linestyle="none",
                            label=label,
                        )
                        if label:
                            star_label = None  # one legend entry for every star
        stages = _stage_changes(histories[0])
        if len(stages) > 1:
            for idx, scenario in stages[1:]:
                boundary = (x[idx - 1] + x[idx]) / 2.0 if idx < length else x[-1]
                for ax in (ax_nodes, ax_reward):
                    ax.axvline(boundary, color=color, linestyle=":", linewidth=1.0, alpha=0.7)
                ax_nodes.annotate(
                    f"→ {scenario}",
                    (boundary, 1.0),
                    xycoords=("data", "axes fraction"),
                    xytext=(2, -10),
                    textcoords="offset points",
                    fontsize=7,
                    color=color,
                )
    ax_nodes.set_ylabel("tree size (nodes)")
    ax_reward.set_ylabel("candidate reward / timestep")
    ax_reward.set_xlabel("total samples in D")
    for ax in (ax_nodes, ax_reward):
        ax.grid(True, alpha=0.3)
    ax_nodes.legend(fontsize=8, loc="lower right")  # sizes grow: the corner stays free
    ax_nodes.set_title(title or "Tree size and reward against samples")
    return _save(fig, path)


#: One curve of :func:`plot_interval_curves`: x values, means, and lower/upper bounds (``None``
#: for no band).
Curve = tuple[Sequence[float], Sequence[float], Sequence[Any] | None, Sequence[Any] | None]


def plot_interval_curves(
    panels: Sequence[Mapping[str, Any]],
    path: str | os.PathLike[str],
    *,
    title: str | None = None,
    xlabel: str = "",
    logx: bool = False,
) -> Path:
    """Side-by-side panels of curves with interval bands, sharing the x axis.

    Each panel is a mapping with ``ylabel``, ``curves`` (label -> :data:`Curve`) and optional
    ``lines`` (label -> ``(value, lo, hi)``: a horizontal line with a band, e.g. the expert) and
    ``percent`` (y as a percentage). Bounds that are ``None`` draw no band.
    """
    if not panels or not any(p.get("curves") for p in panels):
        raise ReportError("plot_interval_curves needs at least one curve")
    fig = _new_figure(max(7.0, 5.2 * len(panels)), 4.4)
    axes = fig.subplots(1, len(panels), squeeze=False)[0]
    for ax, panel in zip(axes, panels, strict=True):
        scale = 100.0 if panel.get("percent") else 1.0
        for k, (label, (x, mean, lo, hi)) in enumerate(panel.get("curves", {}).items()):
            color = _color(label, k)
            xs = np.asarray(x, float)
            ax.plot(xs, np.asarray(mean, float) * scale, "o-", color=color, label=label, lw=1.6,
                    ms=4)
            if lo is not None and hi is not None and all(v is not None for v in (*lo, *hi)):
                ax.fill_between(xs, np.asarray(lo, float) * scale, np.asarray(hi, float) * scale,
                                color=color, alpha=0.15, lw=0)
        for label, (value, lo, hi) in panel.get("lines", {}).items():
            color = _color(label, 0)
            ax.axhline(float(value) * scale, color=color, ls="--", lw=1.2, label=label)
            if lo is not None and hi is not None:
                ax.axhspan(float(lo) * scale, float(hi) * scale, color=color, alpha=0.08, lw=0)
        if logx:
            from matplotlib.ticker import FuncFormatter, NullLocator

            ax.set_xscale("log", base=2)
            ticks = sorted({float(v) for x, *_ in panel.get("curves", {}).values() for v in x})
            if len(ticks) <= 12:
                ax.set_xticks(ticks)
                ax.xaxis.set_minor_locator(NullLocator())
            ax.xaxis.set_major_formatter(FuncFormatter(lambda v, _: f"{v:,.0f}"))
        ax.set_xlabel(xlabel)
        ax.set_ylabel(panel.get("ylabel", ""))
        ax.grid(alpha=0.3)
    axes[0].legend(fontsize=8, loc="best")
    if title:
        fig.suptitle(title)
    return _save(fig, path)


def tree_top_layout(tree: Any, max_depth: int = 3) -> list[dict[str, Any]]:
    """The nodes of ``tree`` down to depth ``max_depth``, placed for drawing: one dict per node
    with ``node`` (id), ``depth``, ``x`` (leaf slots in order, parents centred over their
    children), ``parent``, ``side`` (``"yes"``: the ``<=`` branch, ``"no"``, ``None`` for the
    root), ``text`` (``feature <= threshold`` for a split, the action for a leaf) and ``cut``
    (the number of nodes below it that are not drawn, 0 for a real leaf)."""
    if not isinstance(max_depth, int) or isinstance(max_depth, bool) or max_depth < 0:
        raise ReportError(f"max_depth must be an integer >= 0, got {max_depth!r}")
    left, right = tree.left, tree.right
    feature, threshold, action = tree.feature, tree.threshold, tree.action
    names, actions = tree.feature_names, tree.action_names

    def subtree_size(i: int) -> int:
        size, stack = 0, [i]
        while stack:
            j = stack.pop()
            size += 1
            if left[j] >= 0:
                stack += [int(left[j]), int(right[j])]
        return size

    out: list[dict[str, Any]] = []
    slot = [0.0]

    def place(i: int, depth: int, parent: int | None, side: str | None) -> float:
        entry: dict[str, Any] = {"node": i, "depth": depth, "parent": parent, "side": side}
        out.append(entry)
        is_leaf = left[i] < 0
        act = actions[int(action[i])] if 0 <= int(action[i]) < len(actions) else str(action[i])
        if is_leaf or depth == max_depth:
            entry["text"] = act if is_leaf else f"… → {act}"
            entry["cut"] = 0 if is_leaf else subtree_size(i) - 1
            entry["x"] = slot[0]
            slot[0] += 1.0
            return entry["x"]
        entry["text"] = f"{names[int(feature[i])]}\n<= {float(threshold[i]):.3g}"
        entry["cut"] = 0
        xl = place(int(left[i]), depth + 1, i, "yes")
        xr = place(int(right[i]), depth + 1, i, "no")
        entry["x"] = (xl + xr) / 2
        return entry["x"]

    place(0, 0, None, None)
    return out


def plot_tree_top(
    tree: Any,
    path: str | os.PathLike[str],
    *,
    max_depth: int = 3,
    title: str | None = None,
) -> Path:
    """Draw the top ``max_depth`` levels of a :class:`~msviper_gym.tree.DecisionTree` (in the
    manner of ``sklearn.tree.plot_tree``, with matplotlib only): splits as ``feature <=
    threshold`` boxes, the ``yes`` branch on the left, leaves with their action, and nodes at
    the depth limit with their stored majority action and how many nodes hang below them."""
    nodes = tree_top_layout(tree, max_depth)
    width = max(nodes, key=lambda n: n["x"])["x"] + 1
    depth = max(n["depth"] for n in nodes) + 1
    fig = _new_figure(max(6.0, 1.55 * width), max(2.5, 1.35 * depth + 0.6))
    ax = fig.add_subplot()
    ax.set_axis_off()
    ax.set_xlim(-0.6, width - 0.4)
    ax.set_ylim(-depth + 0.4, 0.6)
    by_id = {n["node"]: n for n in nodes}
    for n in nodes:
        if n["parent"] is None:
            continue
        p = by_id[n["parent"]]
        ax.plot([p["x"], n["x"]], [-p["depth"], -n["depth"]], color="#888888", lw=1, zorder=1)
        ax.text((p["x"] + n["x"]) / 2, -(p["depth"] + n["depth"]) / 2, n["side"], fontsize=7,
                color="#555555", ha="center", va="center",
                bbox={"boxstyle": "round,pad=0.1", "fc": "white", "ec": "none"}, zorder=2)
    for n in nodes:
        is_split = "\n<=" in n["text"]
        text = n["text"] + (f"\n({n['cut']} nodes below)" if n["cut"] else "")
        face = "#e8eef8" if is_split else ("#f3f3f3" if n["cut"] else "#e6f4e6")
        ax.text(n["x"], -n["depth"], text, fontsize=7, ha="center", va="center", zorder=3,
                bbox={"boxstyle": "round,pad=0.3", "fc": face, "ec": "#666666", "lw": 0.8})
    ax.set_title(title or f"top {max_depth} levels of a tree with {tree.n_nodes} nodes "
                 f"(depth {tree.depth})", fontsize=9)
    return _save(fig, path)


def _save(fig: Any, path: str | os.PathLike[str]) -> Path:
    target = Path(path)
    target.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(target, format="png")
    return target


# ---------------------------------------------------------------------------- trajectories
@dataclass
class Trajectory:
    """One recorded episode of one policy, for drawing.

    ``poses`` is ``(T + 1, 3)`` (x, y, heading) from the reset to the last step; ``peds`` is
    ``(T + 1, P, 2)`` pedestrian positions (``None`` when their number changed);
    ``frames`` maps step numbers to ``rgb_array`` frames rendered at those steps (a replay of
    the recorded actions; ``replay_consistent`` says whether the replay retraced the path).

    What the env's own world snapshot adds (:func:`msviper_gym.rollouts.world_snapshot`;
    ``None`` or empty where it gives none): ``target``, the index in ``peds`` of the person
    the robot follows (drawn as "person"); ``extent``, the world rectangle
    ``(left, right, bottom, top)`` its frames show (default: the Indoor renderer's,
    :func:`frame_extent`); ``heights``, a ground elevation grid ``[iy, ix]`` spanning
    ``extent`` (drawn as contours); and ``series``, per-step ``info`` values asked for with
    ``record_trajectory(info_keys=...)`` (``T`` values each, after every step).
    """

    policy: str
    scenario: str | None
    seed: int
    poses: NDArray[np.float64]
    goal: NDArray[np.float64]
    room: tuple[float, float]
    actions: NDArray[np.int64]
    rewards: NDArray[np.float64]
    outcome: str
    dt: float | None
    peds: NDArray[np.float64] | None = None
    frames: dict[int, NDArray[np.uint8]] = field(default_factory=dict)
    replay_consistent: bool = True
    target: int | None = None
    extent: tuple[float, float, float, float] | None = None
    heights: NDArray[np.float64] | None = None
    series: dict[str, NDArray[np.float64]] = field(default_factory=dict)

    @property
    def target_path(self) -> NDArray[np.float64] | None:
        """``(T + 1, 2)`` positions of the followed person (``None`` without one)."""
        if self.target is None or self.peds is None or self.target >= self.peds.shape[1]:
            return None
        return self.peds[:, self.target]

    @property
    def steps(self) -> int:
        """Number of steps taken."""
        return int(self.actions.shape[0])

    @property
    def total_reward(self) -> float:
        """Undiscounted return of the episode."""
        return float(self.rewards.sum())

    @property
    def duration(self) -> float:
        """Episode time in seconds (steps when the env has no ``dt``)."""
        return self.steps * (self.dt if self.dt is not None else 1.0)

    def summary(self) -> dict[str, Any]:
        """JSON-ready description (without the arrays)."""
        return {
            "policy": self.policy,
            "scenario": self.scenario,
            "seed": self.seed,
            "steps": self.steps,
            "episode_time": self.duration,
            "reward": self.total_reward,
            "outcome": self.outcome,
            "start": self.poses[0].tolist(),
            "end": self.poses[-1].tolist(),
            "goal": self.goal.tolist(),
            "frames_at_steps": sorted(self.frames),
            "replay_consistent": self.replay_consistent,
        }


def _is_indoor(env_id: str) -> bool:
    import gymnasium as gym

    try:
        entry = gym.spec(env_id.split(":")[-1]).entry_point
    except gym.error.Error:
        return False
    return isinstance(entry, str) and entry.startswith("msviper_gym.envs.indoor")


def record_trajectory(
    policy: Any,
    env_id: str,
    scenario: str | None,
    seed: int,
    *,
    name: str = "policy",
    max_steps: int | None = None,
    n_frames: int = 4,
    render_size: int | None = None,
    env_kwargs: Mapping[str, Any] | None = None,
    info_keys: Sequence[str] = (),
) -> Trajectory:
    """Run one episode of ``policy`` reset with ``seed`` and record it for drawing.

    ``policy`` is anything :func:`~msviper_gym.rollouts.as_actor` accepts (a tree, a
    TreePolicy, an expert). The episode runs through the evaluation runner
    (:func:`msviper_gym.evaluation.evaluate`, recording positions); then the recorded actions are
    replayed on a fresh env reset with the same seed and ``n_frames`` frames are rendered at
    evenly spaced steps (the first and the last included). ``max_steps`` caps the episode
    (default: the env's ``max_episode_steps``, else 1000). ``env_kwargs`` go to ``gym.make``;
    for msviper-gym's Indoor env the frames leave out the lidar beams (``render_beams=False``)
    unless ``env_kwargs`` says otherwise, and ``render_size`` sets their side in pixels.
    ``info_keys`` are ``info`` entries kept per step as ``Trajectory.series`` (e.g.
    ``"vibration"``). The env is read through its world snapshot
    (:func:`msviper_gym.rollouts.world_snapshot`), so an env that gives its own (the person it
    follows, its frames' extent, its ground heights) gets them drawn.
    """
    import gymnasium as gym

    from msviper_gym.evaluation import evaluate
    from msviper_gym.rollouts import GymEnvFactory, as_actor, world_snapshot

    if n_frames < 1:
        raise ReportError(f"n_frames must be >= 1, got {n_frames}")
    actor = as_actor(policy)
    kwargs: dict[str, Any] = {"render_mode": "rgb_array", **dict(env_kwargs or {})}
    if scenario is not None:
        kwargs["scenario"] = scenario
    if _is_indoor(env_id):
        kwargs.setdefault("render_beams", False)
    if render_size is not None:
        kwargs["render_size"] = int(render_size)

    make_kwargs = {k: v for k, v in kwargs.items() if k != "scenario"}
    result = evaluate(actor, GymEnvFactory(env_id, **make_kwargs), scenario, seeds=[int(seed)],
                      max_steps=max_steps, record=("positions",), info_keys=tuple(info_keys))
    ep = result.recordings[0]
    if "positions" not in ep.extra:
        raise ReportError(
            f"{env_id} has no world snapshot (env.unwrapped.world_snapshot(), or "
            "env.unwrapped.world with robot, goal, room, ped_pos); trajectories need one"
        )
    pose_arr = np.asarray(ep.extra["positions"], dtype=np.float64)
    peds = ep.extra.get("ped_positions")
    goal = np.asarray(ep.extra["goal"], dtype=np.float64)
    extent = ep.extra.get("frame_extent")
    if ep.extra.get("room") is not None:
        room = (float(ep.extra["room"][0]), float(ep.extra["room"][1]))
    else:  # no room: the extent's width and height
        room = (float(extent[1] - extent[0]), float(extent[3] - extent[2])) if extent else (1.0, 1.0)
    heights = ep.extra.get("heights")
    series = {
        key: np.asarray([np.nan if v is None else float(v) for v in ep.extra["info"][key]],
                        dtype=np.float64)
        for key in info_keys
    }
    actions = [int(a) for a in ep.actions]
    outcome = ("collision" if ep.collision else "success" if ep.success
               else "timeout" if (ep.timeout or ep.truncated) else "cut" if ep.cut
               else "terminated")
    dt = ep.dt
    steps = len(actions)
    spaced = np.rint(np.linspace(0, steps, min(n_frames, steps + 1))).astype(int)
    wanted = sorted(set(spaced.tolist()))
    frames: dict[int, NDArray[np.uint8]] = {}
    consistent = True
    replay = gym.make(env_id, **kwargs)
    try:
        replay.reset(seed=int(seed))
        for t in range(steps + 1):
            if t in wanted:
                frame = replay.render()
                if frame is not None:
                    frames[t] = np.asarray(frame, dtype=np.uint8)
            snap = world_snapshot(replay)
            robot = np.asarray(snap["robot"] if snap else np.nan, dtype=np.float64)
            consistent = consistent and bool(np.allclose(robot, pose_arr[t], atol=1e-9))
            if t == steps:
                break
            replay.step(actions[t])
    finally:
        replay.close()

    return Trajectory(
        policy=name,
        scenario=scenario,
        seed=int(seed),
        poses=pose_arr,
        goal=goal,
        room=room,
        actions=np.asarray(actions, dtype=np.int64),
        rewards=np.asarray(ep.rewards, dtype=np.float64),
        outcome=outcome,
        dt=float(dt) if dt is not None else None,
        peds=np.asarray(peds, dtype=np.float64) if isinstance(peds, np.ndarray) else None,
        frames=frames,
        replay_consistent=consistent,
        target=None if ep.extra.get("target") is None else int(ep.extra["target"]),
        extent=None if extent is None else tuple(float(v) for v in extent),  # type: ignore[arg-type]
        heights=None if heights is None else np.asarray(heights, dtype=np.float64),
        series=series,
    )


def frame_extent(room: tuple[float, float], size: int) -> tuple[float, float, float, float]:
    """World coordinates ``(left, right, bottom, top)`` of the edges of a ``size`` × ``size``
    frame of the Indoor renderer for a ``room`` of (width, height) metres: it draws the room at
    a uniform scale, centred, with a 4 % margin and +y up (:mod:`msviper_gym.envs.indoor.render`).
    Pass it to ``imshow(frame, extent=...)`` to draw in metres over the frame."""
    width, height = float(room[0]), float(room[1])
    pad = 0.04 * size
    scale = (size - 2.0 * pad) / max(width, height)
    ox = (size - scale * width) / 2.0
    oy = (size + scale * height) / 2.0
    return (-ox / scale, (size - ox) / scale, (oy - size) / scale, oy / scale)


def _outline() -> list[Any]:
    from matplotlib import patheffects

    return [patheffects.withStroke(linewidth=3.2, foreground="white")]


def _draw_path(
    ax: Any,
    traj: Trajectory,
    color: str,
    *,
    upto: int | None = None,
    label: str | None = None,
    peds: bool = True,
    person_label: str | None = "person",
) -> None:
    end = traj.steps if upto is None else upto
    xy = traj.poses[: end + 1, :2]
    if peds and traj.peds is not None and traj.peds.shape[1]:
        tracks = traj.peds[: end + 1]
        for p in range(tracks.shape[1]):
            if p != traj.target:
                ax.plot(tracks[:, p, 0], tracks[:, p, 1], color="#eb8c28", alpha=0.45,
                        linewidth=1.0)
    person = traj.target_path
    if peds and person is not None:
        _draw_person(ax, person[: end + 1], person_label)
    ax.plot(
        xy[:, 0],
        xy[:, 1],
        color=color,
        linewidth=2.0,
        label=label,
        path_effects=_outline(),
        solid_capstyle="round",
    )
    ax.plot(xy[0, 0], xy[0, 1], marker="o", color=color, markersize=6, markeredgecolor="white")
    if upto is None or upto >= traj.steps:
        marker, mcolor = _OUTCOME_MARKERS.get(traj.outcome, ("D", "#636363"))
        ax.plot(
            xy[-1, 0],
            xy[-1, 1],
            marker=marker,
            color=mcolor,
            markersize=12,
            markeredgecolor="white",
            linestyle="none",
        )


#: Colour of the followed person's path.
PERSON_COLOR = "#c51b1b"


def _draw_person(ax: Any, xy: NDArray[np.float64], label: str | None = "person") -> None:
    """The followed person's path: a dashed red line from a ring (start) to a disc (end)."""
    ax.plot(xy[:, 0], xy[:, 1], color=PERSON_COLOR, linewidth=1.6, linestyle="--", label=label,
            path_effects=_outline())
    ax.plot(xy[0, 0], xy[0, 1], marker="o", markersize=7, markerfacecolor="none",
            markeredgecolor=PERSON_COLOR, markeredgewidth=1.8, linestyle="none")
    ax.plot(xy[-1, 0], xy[-1, 1], marker="o", markersize=6, color=PERSON_COLOR,
            markeredgecolor="white", linestyle="none")


def _background(ax: Any, traj: Trajectory, step: int = 0, *, contours: bool = False) -> None:
    frame = traj.frames.get(step)
    if frame is None:  # no frame: draw the room outline and the goal only
        left, right, bottom, top = traj.extent or (0.0, traj.room[0], 0.0, traj.room[1])
        ax.add_patch(_rect((right - left, top - bottom), (left, bottom)))
        ax.plot(*traj.goal, marker="o", color="#28aa46", markersize=10)
        ax.set_xlim(left, right)
        ax.set_ylim(bottom, top)
    else:
        extent = traj.extent or frame_extent(traj.room, frame.shape[0])
        ax.imshow(frame, extent=extent, origin="upper", interpolation="antialiased")
        ax.set_xlim(extent[0], extent[1])
        ax.set_ylim(extent[2], extent[3])
    if contours and traj.heights is not None and traj.extent is not None:
        _height_contours(ax, traj.heights, traj.extent)


def _height_contours(ax: Any, heights: NDArray[np.float64],
                     extent: tuple[float, float, float, float]) -> None:
    """Labelled contour lines of a ground elevation grid (m) over ``extent``."""
    ny, nx = heights.shape
    x = np.linspace(extent[0], extent[1], nx)
    y = np.linspace(extent[2], extent[3], ny)
    if float(np.ptp(heights)) < 1e-6:
        return
    lines = ax.contour(x, y, heights, levels=10, colors="#3b2f22", linewidths=0.6, alpha=0.7)
    ax.clabel(lines, inline=True, fontsize=6, fmt="%.1f m")


def _rect(room: tuple[float, float], corner: tuple[float, float] = (0, 0)) -> Any:
    from matplotlib.patches import Rectangle

    return Rectangle(corner, room[0], room[1], fill=False, edgecolor="#3c3c3c", linewidth=2)


def _duration(traj: Trajectory, step: int) -> str:
    return f"{step * traj.dt:.1f} s" if traj.dt is not None else f"{step} steps"


def _time(traj: Trajectory, step: int) -> str:
    return f"t = {_duration(traj, step)}"


def plot_trajectory(
    traj: Trajectory,
    path: str | os.PathLike[str],
    *,
    title: str | None = None,
    color: str | None = None,
) -> Path:
    """Draw one episode: the world at the reset (the env's own frame, with contour lines where
    the env gives ground heights) with the robot's path, the pedestrians' tracks (orange; the
    followed person's path dashed red), start (dot) and end (star: goal, cross: collision,
    square: timeout); below, the frames rendered during the episode with the path so far."""
    fig = _new_figure(8.0, 10.2)
    strip = sorted(traj.frames)
    grid = fig.add_gridspec(2, max(1, len(strip)), height_ratios=[3.2, 1.0])
    ax = fig.add_subplot(grid[0, :])
    color = color or _color(traj.policy, 0)
    _background(ax, traj, 0, contours=True)
    _draw_path(ax, traj, color)
    if traj.target_path is not None:
        ax.legend(fontsize=9, loc="best", framealpha=0.85)
    ax.set_title(title or _trajectory_title(traj), fontsize=11)
    ax.set_xlabel("x (m)")
    ax.set_ylabel("y (m)")
    for k, step in enumerate(strip):
        sub = fig.add_subplot(grid[1, k])
        _background(sub, traj, step)
        _draw_path(sub, traj, color, upto=step, peds=False)
        sub.set_title(_time(traj, step), fontsize=9)
        sub.set_xticks([])
        sub.set_yticks([])
    return _save(fig, path)


def _crop(ax: Any, points: Sequence[NDArray[np.float64]], margin: float) -> None:
    """Limit ``ax`` to a square around ``points`` with ``margin`` (m), inside its limits."""
    xy = np.vstack(points)
    lo, hi = xy.min(axis=0) - margin, xy.max(axis=0) + margin
    centre, half = (lo + hi) / 2.0, float((hi - lo).max()) / 2.0
    (x0, x1), (y0, y1) = ax.get_xlim(), ax.get_ylim()
    ax.set_xlim(max(x0, centre[0] - half), min(x1, centre[0] + half))
    ax.set_ylim(max(y0, centre[1] - half), min(y1, centre[1] + half))


def _trajectory_title(traj: Trajectory) -> str:
    where = f"{traj.scenario}, seed {traj.seed}" if traj.scenario else f"seed {traj.seed}"
    return (
        f"{traj.policy}: {traj.outcome} after {_duration(traj, traj.steps)} "
        f"(reward {traj.total_reward:.2f}) — {where}"
    )


def plot_trajectories(
    trajectories: Mapping[str, Trajectory],
    path: str | os.PathLike[str],
    *,
    title: str | None = None,
    series: str | None = None,
    series_label: str | None = None,
    crop: float | None = None,
) -> Path:
    """Draw several policies' episodes of the same seed over one background (the world at the
    reset, from the first trajectory's frame, with contour lines where the env gives ground
    heights), one colour per policy; the followed person's path (where the env has one) is
    the first episode's. ``series``: a per-step ``info`` key the trajectories recorded
    (``Trajectory.series``, e.g. ``"vibration"``), drawn below against time, one line per
    policy (``series_label`` names its axis). ``crop``: show only the paths and the goal with
    this margin (m), a square, instead of the whole world."""
    if not trajectories:
        raise ReportError("plot_trajectories needs at least one trajectory")
    first = next(iter(trajectories.values()))
    if series is None:
        fig = _new_figure(7.5, 7.5)
        ax = fig.add_subplot(1, 1, 1)
    else:
        missing = [n for n, t in trajectories.items() if series not in t.series]
        if missing:
            raise ReportError(f"trajectory {missing[0]!r} recorded no {series!r} series "
                              f"(record_trajectory(info_keys=[{series!r}]))")
        fig = _new_figure(7.5, 10.0)
        grid = fig.add_gridspec(2, 1, height_ratios=[3.0, 1.1])
        ax = fig.add_subplot(grid[0, 0])
    _background(ax, first, 0, contours=True)
    several = len(trajectories) > 1
    for k, (name, traj) in enumerate(trajectories.items()):
        label = f"{name}: {traj.outcome}, {_duration(traj, traj.steps)}"
        _draw_path(ax, traj, _color(name, k), label=label, peds=k == 0,
                   person_label=f"person ({name}'s episode)" if several else "person")
    ax.legend(fontsize=9, loc="best", framealpha=0.85)
    if crop is not None:
        _crop(ax, [t.poses[:, :2] for t in trajectories.values()] + [first.goal[None, :2]],
              float(crop))
    where = f"{first.scenario}, seed {first.seed}" if first.scenario else f"seed {first.seed}"
    ax.set_title(title or f"Same start, same seed: {where}", fontsize=11)
    ax.set_xlabel("x (m)")
    ax.set_ylabel("y (m)")
    if series is not None:
        low = fig.add_subplot(grid[1, 0])
        for k, (name, traj) in enumerate(trajectories.items()):
            values = traj.series[series]
            step = traj.dt if traj.dt is not None else 1.0
            t = step * np.arange(1, len(values) + 1)
            mean = float(np.nanmean(values)) if len(values) else float("nan")
            low.plot(t, values, color=_color(name, k), linewidth=1.4,
                     label=f"{name}: mean {mean:.3f}")
        low.set_xlabel("time (s)" if first.dt is not None else "step")
        low.set_ylabel(series_label or series)
        low.grid(alpha=0.3)
        low.legend(fontsize=8, loc="best", framealpha=0.85)
    return _save(fig, path)
