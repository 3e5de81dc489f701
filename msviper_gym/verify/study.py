"""The verification study: the shipped spec on the committed trees, repaired and measured.

``python -m msviper_gym.verify.study --out reports/verification`` regenerates
``reports/verification/README.md``, ``results.json`` and the robustness plots from the trees in
the repository:

1. **Verify** ``specs/indoor-safety.toml`` on every tree of the Table I reports
   (:data:`REPORTS`): ``reports/table1/trees`` (distilled from the 15-action expert) and
   ``reports/table1/standard-actions/trees`` (from the 6-action expert). Each report's
   ``results.json`` says which expert, which env kwargs (``action_set``) and which capacity
   (``max_leaf_nodes``) its trees have; each tree is compiled against its own action table and
   run in its own env. Per property: holds or not, and how many leaves violate it of those
   whose box meets its region.
2. **Repair** every tree with ``verified-repair`` (:func:`repair_tree`), which assigns only
   actions of the tree's action set, re-verify (every property must then be proved), and count
   N+ against the tree's size.
3. **Measure** original and repaired trees on held-out ``crowd`` episodes with
   :func:`msviper_gym.evaluation.evaluate` (seeds of the ``TEST`` range, at an offset that no
   other experiment uses: ``TEST.block(seed, n, offset=800)``).
4. **Robustness**: certificates (:mod:`msviper_gym.verify.robustness`) of each report's seed-0
   trees, original and repaired, on the states a few ``crowd`` episodes of that report's
   seed-0 MSVIPER tree (else its first tree) visit.

Everything is seeded; rerun the command after new trees are committed (e.g. a Table I rerun).
``--render-only`` rewrites the README from ``results.json`` without running anything.
"""

from __future__ import annotations

import argparse
import gzip
import json
import math
import re
import sys
import time
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np

from msviper_gym.tree import DecisionTree
from msviper_gym.verify import compile_for_tree, load_spec, verify
from msviper_gym.verify.compile import region_mask
from msviper_gym.verify.repair import repair_tree
from msviper_gym.verify.robustness import certify_states, plot_robustness

__all__ = ["SEED_OFFSET", "main", "render", "run_study"]

#: Offset of the study's evaluation episodes within each seed's block of the TEST range (Table I
#: uses offsets 0.., the demo's fixes 500..).
SEED_OFFSET = 800
ENV_ID = "MSViper/Indoor-v0"
COMMAND = "python -m msviper_gym.verify.study --out reports/verification"
#: The reports whose ``trees/`` the study verifies: Table I with the 15-action expert and with
#: the 6-action expert.
REPORTS = ("reports/table1", "reports/table1/standard-actions")


def _load(path: Path | tuple[Path, str]) -> DecisionTree:
    """A tree file, or ``(root, "git:PATH")``: the file as committed at ``HEAD``."""
    if isinstance(path, tuple):
        import subprocess

        root, spec = path
        data = subprocess.run(["git", "-C", str(root), "show", f"HEAD:{spec[4:]}"],
                              check=True, capture_output=True).stdout
        if spec.endswith(".gz"):
            data = gzip.decompress(data)
        return DecisionTree.from_dict(json.loads(data.decode("utf-8")))
    if path.suffix == ".gz":
        with gzip.open(path, "rt", encoding="utf-8") as fh:
            return DecisionTree.from_dict(json.load(fh))
    return DecisionTree.load(path)


def _is_tree(name: str) -> bool:
    return name.endswith(".json") or name.endswith(".json.gz")


def _report_info(root: Path, report: str) -> dict[str, Any]:
    """What the report's ``results.json`` says about its trees: expert, env kwargs, capacity
    (empty where it has none, e.g. a test's bare folder)."""
    path = root / report / "results.json"
    try:
        res = json.loads(path.read_text(encoding="utf-8"))
    except (OSError, ValueError):
        return {}
    expert = res.get("expert") or {}
    config = res.get("config") or {}
    return {"expert": expert.get("path"), "expert_actions": expert.get("n_actions"),
            "env_kwargs": dict(expert.get("env_kwargs") or {}),
            "max_leaf_nodes": config.get("max_leaf_nodes")}


def _trees(root: Path) -> list[tuple[str, str, str]]:
    """``(group, name, file)`` of every committed tree: the working tree's files, or, for a
    folder missing or empty there (being regenerated), the files committed at ``HEAD``
    (``git:PATH``). ``group`` is the report's path under ``reports/``."""
    import subprocess

    out = []
    for report in REPORTS:
        d = f"{report}/trees"
        folder = root / d
        files = []
        if folder.is_dir():
            files = [str(p.relative_to(root)) for p in sorted(folder.iterdir()) if _is_tree(p.name)]
        if not files:
            ls = subprocess.run(["git", "-C", str(root), "ls-tree", "--name-only", f"HEAD:{d}"],
                                capture_output=True, text=True)
            files = [f"git:{d}/{n}" for n in sorted(ls.stdout.split()) if _is_tree(n)]
        for f in files:
            name = f.rsplit("/", 1)[-1].removesuffix(".gz").removesuffix(".json")
            out.append((report.removeprefix("reports/"), name, f))
    return out


def _action_set(tree: DecisionTree, info: dict[str, Any]) -> str:
    """The action set the tree runs in: its report's env kwargs, else its number of actions;
    checked against the tree."""
    from msviper_gym.actions import ACTION_SETS

    name = info.get("env_kwargs", {}).get("action_set")
    if name is None:
        name = next((k for k, t in ACTION_SETS.items() if t.n == tree.n_actions), "expanded")
    if ACTION_SETS[name].n != tree.n_actions:
        raise ValueError(f"the tree has {tree.n_actions} actions but its report's env has the "
                         f"{name!r} action set ({ACTION_SETS[name].n} actions)")
    return name


def _open(root: Path, file: str) -> DecisionTree:
    return _load((root, file)) if file.startswith("git:") else _load(root / file)


def _method(name: str) -> tuple[int | None, str]:
    m = re.match(r"seed(\d+)-([\w-]+)$", name)
    return (int(m.group(1)), m.group(2)) if m else (None, name)


def _env(action_set: str) -> Any:
    from msviper_gym.rollouts import GymEnvFactory

    return GymEnvFactory(ENV_ID, action_set=action_set)


def _metrics(tree: DecisionTree, n: int, seed: int, action_set: str) -> dict[str, Any]:
    from msviper_gym.evaluation import evaluate
    from msviper_gym.seeds import TEST

    seeds = TEST.block(seed, n, offset=SEED_OFFSET)
    s = evaluate(tree, _env(action_set), "crowd", n, seeds[0]).summary
    return {k: s.get(k) for k in ("success_rate", "collision_rate", "timeout_rate",
                                  "freezing_rate", "reward_per_timestep")} | {
        "seeds": [seeds[0], seeds[-1]]}


def _states(tree: DecisionTree, n: int, seed: int, action_set: str) -> np.ndarray:
    from msviper_gym.rollouts import RolloutEngine, as_actor
    from msviper_gym.seeds import TEST

    seeds = list(TEST.block(seed, n, offset=SEED_OFFSET + 100))
    engine = RolloutEngine("inprocess")
    try:
        eps = engine.run(as_actor(tree), _env(action_set), "crowd", seeds, 400,
                         env_seed=seeds[0], record_obs=True)
    finally:
        engine.close()
    return np.concatenate([np.asarray(e.obs, dtype=np.float32) for e in eps])


def run_study(
    root: Path, out: Path, *, spec_path: Path, episodes: int = 30, robustness_episodes: int = 3,
    repair_groups: Sequence[str] | None = None, log: Any = print,
) -> dict[str, Any]:
    """Run the study (module docstring) and return the results (also written to ``out``).

    ``repair_groups``: the groups (report paths under ``reports/``) whose trees are repaired
    and measured; default all.
    """
    from msviper_gym.actions import action_table

    spec = load_spec(spec_path)
    rows: list[dict[str, Any]] = []
    repaired: dict[tuple[str, str], DecisionTree] = {}
    originals: dict[tuple[str, str], DecisionTree] = {}
    infos = {r.removeprefix("reports/"): _report_info(root, r) for r in REPORTS}
    for group, name, file in _trees(root):
        try:
            tree = _open(root, file)
        except (OSError, ValueError) as exc:  # a file removed or rewritten meanwhile
            log(f"{group}/{name}: skipped, cannot read {file}: {exc}")
            continue
        info = infos.get(group, {})
        aset = _action_set(tree, info)
        compiled = compile_for_tree(tree, spec, actions=action_table(aset))
        t0 = time.perf_counter()
        res = verify(tree, compiled, max_witnesses=1)
        row: dict[str, Any] = {
            "group": group, "tree": name, "file": file, "method": _method(name)[1],
            "seed": _method(name)[0], "action_set": aset, "n_actions": tree.n_actions,
            "expert": info.get("expert"), "max_leaf_nodes": info.get("max_leaf_nodes"),
            "leaves": tree.n_leaves, "nodes": tree.n_nodes, "depth": tree.depth,
            "verify_s": time.perf_counter() - t0,
            "properties": {
                r.name: {"status": r.status, "violating": len(r.violating), "meeting": r.meeting,
                         "undecided": len(r.undecided),
                         "nodes_testing_region": _nodes_testing(tree, compiled.get(r.name))}
                for r in res
            },
        }
        if repair_groups is None or group in repair_groups:
            fixed = tree.copy()
            t0 = time.perf_counter()
            rep = repair_tree(fixed, compiled)
            used = sorted({int(a) for a in fixed.action[fixed.is_leaf]})
            row["repair"] = {
                "n_plus": rep.n_plus, "nodes_after": fixed.n_nodes, "leaves_after": fixed.n_leaves,
                "depth_after": fixed.depth,
                "leaves_edited": len({e["leaf"] for e in rep.edits}), "rounds": rep.rounds,
                "all_hold_after": rep.after.all_hold, "seconds": time.perf_counter() - t0,
                "actions_after": used,
                "new_actions": dict(sorted(_count(
                    e.get("new_action_name", "prev_action") for e in rep.edits).items())),
            }
            if used and used[-1] >= action_table(aset).n:  # the repair's own guarantee
                raise AssertionError(f"{group}/{name}: repair assigned ids {used} outside the "
                                     f"{aset!r} action set")
            repaired[group, name] = fixed
            originals[group, name] = tree
        log(f"{group}/{name}: {res.counts()}" + (
            f", repaired with N+={row['repair']['n_plus']}" if "repair" in row else ""))
        rows.append(row)
        _checkpoint(out, rows)
    # held-out crowd episodes, before and after the repair
    for row in rows:
        key = (row["group"], row["tree"])
        if key in repaired:
            seed = row["seed"] or 0
            row["crowd_before"] = _metrics(originals[key], episodes, seed, row["action_set"])
            row["crowd_after"] = _metrics(repaired[key], episodes, seed, row["action_set"])
            log(f"crowd {key}: success {row['crowd_before']['success_rate']} -> "
                f"{row['crowd_after']['success_rate']}, collisions "
                f"{row['crowd_before']['collision_rate']} -> {row['crowd_after']['collision_rate']}")
            _checkpoint(out, rows)
    # robustness, per report, on states visited by its seed-0 MSVIPER tree
    robust: dict[str, Any] = {}
    summaries = {}
    meta = []
    for group in dict.fromkeys(r["group"] for r in rows):
        if robustness_episodes <= 0:
            break
        grows = [r for r in rows if r["group"] == group]
        source = next((r for r in grows if r["method"] == "msviper" and r["seed"] == 0), grows[0])
        key = (group, source["tree"])
        X = _states(originals.get(key) or _open(root, source["file"]), robustness_episodes, 0,
                    source["action_set"])
        label = _label(group)
        for r in grows:
            if r["seed"] != source["seed"]:
                continue
            k = (group, r["tree"])
            s = certify_states(originals.get(k) or _open(root, r["file"]), X)
            summaries[f"{label} {r['method']}"] = s
            robust[f"{group}/{r['tree']}"] = s.to_dict()
            if k in repaired:
                s2 = certify_states(repaired[k], X)
                summaries[f"{label} {r['method']} (repaired)"] = s2
                robust[f"{group}/{r['tree']} (repaired)"] = s2.to_dict()
        cspec = compile_for_tree(_open(root, source["file"]), spec,
                                 actions=action_table(source["action_set"]))
        meta.append({"group": group, "n": int(X.shape[0]), "source_tree": source["tree"],
                     "episodes": robustness_episodes,
                     "in_region": {cp.name: float(region_mask(cp, cspec.domain,
                                                              X.astype(np.float64)).mean())
                                   for cp in cspec.properties}})
    for m in meta:  # one plot per expert: its seed-0 trees, and the source tree repaired
        label = _label(m["group"])
        picked = {k: v for k, v in summaries.items() if k.startswith(label + " ")
                  and (not k.endswith("(repaired)") or k == f"{label} msviper (repaired)")}
        m["plot"] = _plot_name(m["group"])
        out.mkdir(parents=True, exist_ok=True)
        plot_robustness(picked, out / m["plot"],
                        title=f"{label} trees: robustness on {m['n']} states of "
                              f"{robustness_episodes} crowd episodes of {m['source_tree']}")
    if meta:
        robust["_states"] = meta
    results = {
        "command": COMMAND, "spec": str(spec_path.relative_to(root)),
        "properties": [{"name": p.name, "description": p.description, "claim": p.claim.kind,
                        "actions": list(p.claim.actions)} for p in spec.properties],
        "env": ENV_ID, "scenario": "crowd", "episodes": episodes, "seed_offset": SEED_OFFSET,
        "reports": {g: i for g, i in infos.items() if any(r["group"] == g for r in rows)},
        "trees": rows, "robustness": robust,
    }
    out.mkdir(parents=True, exist_ok=True)
    (out / "results.json").write_text(json.dumps(_clean(results), indent=2) + "\n",
                                      encoding="utf-8")
    (out / "README.md").write_text(_markdown(results), encoding="utf-8")
    (out / "partial.json").unlink(missing_ok=True)
    return results


def _nodes_testing(tree: DecisionTree, cp: Any) -> int:
    """How many inner nodes of ``tree`` test a feature the property's region constrains."""
    nodes = tree.preorder
    inner = nodes[~tree.is_leaf[nodes]]
    return int(np.isin(tree.feature[inner], cp.features).sum())


_METHOD_ORDER = ("msviper", "ssviper", "viper", "bc", "bc-aggregated")


def _methods(rows: Sequence[dict[str, Any]]) -> list[str]:
    found = list(dict.fromkeys(r["method"] for r in rows))
    return sorted(found, key=lambda m: (_METHOD_ORDER.index(m) if m in _METHOD_ORDER
                                        else len(_METHOD_ORDER), m))


def _count(items: Any) -> dict[str, int]:
    out: dict[str, int] = {}
    for x in items:
        out[str(x)] = out.get(str(x), 0) + 1
    return out


def _plot_name(group: str) -> str:
    return "robustness.png" if _label(group) == "15-action" else "robustness-6-action.png"


def _label(group: str) -> str:
    """A short name of a report: which expert's action set its trees have."""
    return "6-action" if group.endswith("standard-actions") else "15-action"


def _checkpoint(out: Path, rows: list[dict[str, Any]]) -> None:
    """The rows so far, so that an interrupted run leaves what it measured."""
    out.mkdir(parents=True, exist_ok=True)
    (out / "partial.json").write_text(json.dumps(_clean(rows), indent=2) + "\n",
                                      encoding="utf-8")


def _clean(v: Any) -> Any:
    if isinstance(v, dict):
        return {str(k): _clean(x) for k, x in v.items()}
    if isinstance(v, (list, tuple)):
        return [_clean(x) for x in v]
    if isinstance(v, float):
        return None if not math.isfinite(v) else round(v, 6)
    if isinstance(v, np.generic):
        return _clean(v.item())
    return v


def _fmt(v: Any, pct: bool = False) -> str:
    if v is None:
        return "–"
    if pct:
        return f"{100 * v:.0f}%"
    return f"{v:.3g}" if isinstance(v, float) else str(v)


def _cell(q: dict[str, Any]) -> str:
    if q["status"] == "holds":
        return "**holds**"
    if q["status"] == "unknown":
        return f"unknown ({q['undecided']})"
    return f"{q['violating']} / {q['meeting']}"


def _mean(xs: Sequence[float | None]) -> float | None:
    v = [x for x in xs if x is not None]
    return float(np.mean(v)) if v else None


def _forward_is_fast(rows: Sequence[dict[str, Any]]) -> list[str]:
    """Labels of the reports whose action set has no reduced-speed forward action."""
    from msviper_gym.actions import action_table
    from msviper_gym.verify.compile import action_set

    out = []
    for g in _groups(list(rows)):
        table = action_table(next(r["action_set"] for r in rows if r["group"] == g))
        if np.array_equal(action_set("forward", table, table.n),
                          action_set("fast", table, table.n)):
            out.append(_label(g))
    return out


def _visit_share(res: dict[str, Any], prop: str) -> float:
    """The smallest share, over the reports, of the robustness states inside ``prop``'s region."""
    meta = res.get("robustness", {}).get("_states") or []
    shares = [m["in_region"][prop] for m in meta if prop in m.get("in_region", {})]
    return min(shares) if shares else 0.0


def _visits(res: dict[str, Any], prop: str) -> str:
    """The share of the robustness states inside ``prop``'s region, per report ('' if none)."""
    meta = res.get("robustness", {}).get("_states") or []
    parts = [f"{100 * m['in_region'][prop]:.1f}% ({_label(m['group'])})" for m in meta
             if prop in m.get("in_region", {})]
    return " and ".join(parts)


def _range(xs: Sequence[int]) -> str:
    return f"{min(xs)}" if min(xs) == max(xs) else f"{min(xs)}–{max(xs)}"


def _groups(rows: list[dict[str, Any]]) -> list[str]:
    return list(dict.fromkeys(r["group"] for r in rows))


def _markdown(res: dict[str, Any]) -> str:
    props = [p["name"] for p in res["properties"]]
    short = {p: f"P{k + 1}" for k, p in enumerate(props)}
    rows = res["trees"]
    groups = _groups(rows)
    L = [
        "# Verification of the committed Table I trees",
        "",
        "Regenerate this report (and `results.json`, the robustness plots) with",
        "",
        f"    {res['command']}",
        "",
        f"The spec is `{res['spec']}`; each property is decided exactly on the trees' leaf boxes "
        "(the turning-circle property, which has a linear constraint, by HiGHS). A property "
        "*holds* only with a proof; a violated one lists every violating leaf, each with a "
        "witness observation checked by running the tree on it.",
        "",
        "## The trees",
        "",
        "| report | expert | action set (ids) | capacity | trees |",
        "|---|---|---|---|---:|",
    ]
    caps = set()
    for g in groups:
        info = res.get("reports", {}).get(g, {})
        gr = [r for r in rows if r["group"] == g]
        cap = info.get("max_leaf_nodes")
        caps.add(cap)
        L.append(f"| `reports/{g}` | `{info.get('expert') or '?'}` | {gr[0]['action_set']} "
                 f"(0–{gr[0]['n_actions'] - 1}) | "
                 + (f"{cap} leaves (≤ {2 * cap - 1} nodes)" if cap else "–")
                 + f" | {len(gr)} |")
    L += ["",
          "Each tree is compiled against its own action table and run in its own env (the "
          "expert's env kwargs, from the report's `results.json`). **Capacity**: only the "
          "default capacity is committed"
          + (f" ({', '.join(str(c) for c in sorted(c for c in caps if c))} leaves)" if any(caps)
             else "")
          + "; the capacity sweep's trees (16–512 leaves) stay in the reports' `runs/` folders, "
          "which are not committed, so this report has one capacity only. Table II's trees are "
          "left out (not Table I; they were being regenerated when this report was made).",
          "",
          "## The properties", "",
          "| | property | claim | meaning |",
          "|---|---|---|---|"]
    for p in res["properties"]:
        L.append(f"| {short[p['name']]} | `{p['name']}` | {p['claim']} "
                 f"{', '.join(map(str, p['actions']))} | {p['description']} |")
    L += ["", "## Which properties hold", "",
          "Each cell: **holds**, or violating leaves / leaves whose box meets the region.", ""]
    for g in groups:
        L += [f"### {_label(g)} trees (`reports/{g}`)", "",
              "| tree | leaves | " + " | ".join(short[p] for p in props) + " |",
              "|---|---:|" + "---|" * len(props)]
        for r in (x for x in rows if x["group"] == g):
            L.append(f"| {r['tree']} | {r['leaves']} | "
                     + " | ".join(_cell(r["properties"][p]) for p in props) + " |")
        L.append("")
    L += ["### By method", "",
          "Per expert and method, over the seeds: how many trees the property holds on, the "
          "mean number of violating leaves (of 128), and the mean number of the tree's 127 "
          "inner nodes that test a feature the property's region constrains (*tests*).", "",
          "| expert | method | " + " | ".join(short[p] for p in props) + " |",
          "|---|---|" + "---|" * len(props)]
    for g in groups:
        gr = [r for r in rows if r["group"] == g]
        for m in _methods(gr):
            rs = [r for r in gr if r["method"] == m]
            cells = []
            for p in props:
                held = sum(r["properties"][p]["status"] == "holds" for r in rs)
                viol = np.mean([r["properties"][p]["violating"] for r in rs])
                tests = [r["properties"][p].get("nodes_testing_region") for r in rs]
                cells.append(f"{held}/{len(rs)} hold, {viol:.3g} leaves"
                             + (f", {np.mean(tests):.3g} tests" if None not in tests else ""))
            L.append(f"| {_label(g)} | {m} | " + " | ".join(cells) + " |")
    L.append("")
    rep = [r for r in rows if "repair" in r]
    if rep:
        L += ["## Repair (`verified-repair`) and what it does in `crowd`", "",
              f"Held-out `crowd` episodes: {res['episodes']} per tree, the same seeds before and "
              f"after (TEST range, offset {res['seed_offset']}), each tree in its own env. N+ is "
              "the number of nodes the repair added or changed (the fixes' measure); the repair "
              "assigns only actions of the tree's action set.", ""]
        for g in groups:
            gr = [r for r in rep if r["group"] == g]
            if not gr:
                continue
            L += [f"### {_label(g)} trees", "",
                  "| tree | nodes | N+ | N+ / nodes | leaf edits | all proved after | success "
                  "before → after | collisions before → after | timeouts before → after |",
                  "|---|---:|---:|---:|---:|---|---|---|---|"]
            for r in gr:
                b, a, q = r.get("crowd_before") or {}, r.get("crowd_after") or {}, r["repair"]
                L.append(
                    f"| {r['tree']} | {r['nodes']} → {q['nodes_after']} | {q['n_plus']} | "
                    f"{q['n_plus'] / max(r['nodes'], 1):.1f} | {q['leaves_edited']} | "
                    f"{q['all_hold_after']} | "
                    f"{_fmt(b.get('success_rate'), True)} → {_fmt(a.get('success_rate'), True)} | "
                    f"{_fmt(b.get('collision_rate'), True)} → "
                    f"{_fmt(a.get('collision_rate'), True)} | "
                    f"{_fmt(b.get('timeout_rate'), True)} → {_fmt(a.get('timeout_rate'), True)} |")
            L.append("")
        L += ["### By method (mean over seeds)", "",
              "| expert | method | N+ | N+ / nodes | success before → after | collisions before →"
              " after | timeouts before → after | actions the repair gave (leaf parts) |",
              "|---|---|---:|---:|---|---|---|---|"]
        for g in groups:
            gr = [r for r in rep if r["group"] == g]
            for m in _methods(gr):
                rs = [r for r in gr if r["method"] == m]

                def ba(k: str, rs: list[dict[str, Any]] = rs) -> str:
                    b = _mean([(r.get("crowd_before") or {}).get(k) for r in rs])
                    a = _mean([(r.get("crowd_after") or {}).get(k) for r in rs])
                    return f"{_fmt(b, True)} → {_fmt(a, True)}"

                acts: dict[str, int] = {}
                for r in rs:
                    for k, v in r["repair"].get("new_actions", {}).items():
                        acts[k] = acts.get(k, 0) + v
                top = ", ".join(f"{k} {v}" for k, v in sorted(acts.items(), key=lambda kv: -kv[1]))
                L.append(
                    f"| {_label(g)} | {m} | {np.mean([r['repair']['n_plus'] for r in rs]):.0f} | "
                    f"{np.mean([r['repair']['n_plus'] / r['nodes'] for r in rs]):.1f} | "
                    f"{ba('success_rate')} | {ba('collision_rate')} | {ba('timeout_rate')} | "
                    f"{top} |")
        L.append("")
    rob = {k: v for k, v in res.get("robustness", {}).items() if not k.startswith("_")}
    if rob:
        meta = res["robustness"]["_states"]
        src = "; ".join(f"{m['n']} states of {m['episodes']} `crowd` episodes of "
                        f"{_label(m['group'])} `{m['source_tree']}`" for m in meta)
        L += ["## Robustness", "",
              f"Certificates on the states the seed-0 MSVIPER tree of each expert visits ({src}), "
              "for that expert's seed-0 trees: the L∞ radius of the goal distance and angle "
              "(cells and previous action fixed) and the fewest occupancy-cell flips (the rest "
              "fixed) under which each tree's action can change — exact, from the leaf boxes.",
              "", *[f"![robustness of the {_label(m['group'])} trees]({m['plot']})"
                    for m in meta if m.get("plot")], "",
              "(Each plot: the seed-0 trees and the repaired MSVIPER tree; the table has every "
              "tree.)", "",
              "| tree | median L∞ radius | no goal change alters the action | states changed "
              "by 1 flip | median flips | never changed by flips |",
              "|---|---:|---:|---:|---:|---:|"]
        for k, v in rob.items():
            lr, cf = v.get("linf_radius") or {}, v.get("cell_flips") or {}
            L.append(f"| {k} | {_fmt(lr.get('median'))} | {v.get('linf_unbounded')} | "
                     f"{_fmt(v.get('cell_flips_share_1'), True)} | {_fmt(cf.get('median'))} | "
                     f"{v.get('cell_flips_never')} |")
        L.append("")
    L += ["## Findings", "", *_findings(res, props, short), ""]
    return "\n".join(L)


def _findings(res: dict[str, Any], props: list[str], short: dict[str, str]) -> list[str]:
    rows = res["trees"]
    desc = {p["name"]: p for p in res["properties"]}
    out = []
    for p in props:
        held = [f"{_label(r['group'])} {r['tree']}" for r in rows
                if r["properties"][p]["status"] == "holds"]
        bad = [r for r in rows if r["properties"][p]["status"] != "holds"]
        frac = [r["properties"][p]["violating"] / max(r["properties"][p]["meeting"], 1)
                for r in bad]
        viol = [r["properties"][p]["violating"] for r in bad]
        line = f"- {short[p]} `{p}` ({desc[p]['claim']} {', '.join(map(str, desc[p]['actions']))})"
        if not bad:
            line += f" holds on all {len(rows)} trees."
        elif not held:
            line += (f" holds on none of the {len(rows)} trees: {min(viol)}–{max(viol)} leaves "
                     f"of 128 break it (a median {100 * float(np.median(frac)):.0f}% of those "
                     "whose box meets its region).")
        else:
            names = ", ".join(_label(r["group"]) + " " + r["tree"] for r in bad[:6])
            line += (f" holds on {len(held)} of {len(rows)} trees; it fails on {names}"
                     f"{', ...' if len(bad) > 6 else ''} ({_range(viol)} "
                     f"leaf{'' if max(viol) == 1 else 'ves'} each).")
        out.append(line)
        tests = [r["properties"][p].get("nodes_testing_region") for r in bad]
        if bad and None not in tests and max(tests) <= 0.05 * max(r["nodes"] for r in bad):
            out.append(
                f"  The features its region bounds are tested by {_range(tests)} of a tree's "
                f"inner nodes ({sum(t == 0 for t in tests)} of the {len(bad)} trees never test "
                "them), so nearly every leaf's box reaches into the region and keeps the action "
                "it has elsewhere: the distilled trees spend no capacity on these states"
                + (f" ({visits} of the states the seed-0 MSVIPER trees visit in the robustness "
                   "episodes lie in the region)"
                   if (visits := _visits(res, p)) else "")
                + "; an obstacle this close ahead is a collision within two full-speed steps."
            )
        elif bad and _visit_share(res, p) >= 0.1 and (visits := _visits(res, p)):
            out.append(
                f"  Its region is no rare corner: {visits} of the states the seed-0 MSVIPER "
                "trees visit in the robustness episodes lie in it, and the trees test its "
                f"features at {_range(tests)} inner nodes; they do give the forbidden actions "
                "there, as distilled."
            )
    same = _forward_is_fast(rows)
    if same:
        out.append(
            f"- In the {', '.join(same)} set every forward action is at full speed, so "
            "there \"never fast\" forbids all forward motion: P2 is P1 on a larger region "
            "(the same leaves violate both), and its repair leaves the tree only stop and "
            "turning on the spot there."
        )
    rep = [r for r in rows if "repair" in r]
    if rep:
        ratio = [r["repair"]["n_plus"] / max(r["nodes"], 1) for r in rep]
        ok = all(r["repair"]["all_hold_after"] for r in rep)
        out.append(
            f"- The repair proves every property on {'all' if ok else 'not all'} {len(rep)} "
            f"repaired trees. Its cost is N+ = {min(r['repair']['n_plus'] for r in rep)} to "
            f"{max(r['repair']['n_plus'] for r in rep)} on "
            f"{_range([r['nodes'] for r in rep])}-node trees, {min(ratio):.1f}–{max(ratio):.1f}× "
            "the tree's size (trees of "
            f"{min(r['repair']['nodes_after'] for r in rep)}–"
            f"{max(r['repair']['nodes_after'] for r in rep)} nodes after): the trees hardly ever "
            "test the cells these properties are about, so a violating leaf's box usually spans "
            "the region's boundary and must be cut along it, one cell per split."
        )
        for g in _groups(rep):
            gr = [r for r in rep if r["group"] == g and r.get("crowd_before")
                  and r.get("crowd_after") and r["crowd_before"]["success_rate"] is not None]
            if not gr:
                continue
            d = {k: np.array([r["crowd_after"][k] - r["crowd_before"][k] for r in gr])
                 for k in ("success_rate", "collision_rate", "timeout_rate")}
            out.append(
                f"- {_label(g)} trees in `crowd` ({res['episodes']} held-out episodes each, "
                f"{len(gr)} trees): the repair changes success by "
                f"{100 * d['success_rate'].mean():+.1f} points, collisions by "
                f"{100 * d['collision_rate'].mean():+.1f} and timeouts by "
                f"{100 * d['timeout_rate'].mean():+.1f} on average (success up on "
                f"{int((d['success_rate'] > 0).sum())}, down on "
                f"{int((d['success_rate'] < 0).sum())}; collisions down on "
                f"{int((d['collision_rate'] < 0).sum())}, up on "
                f"{int((d['collision_rate'] > 0).sum())}; one episode is "
                f"{100 / res['episodes']:.1f} points)."
            )
    rob = {k: v for k, v in res.get("robustness", {}).items()
           if not k.startswith("_") and "repaired" not in k}
    if rob:
        one = [v["cell_flips_share_1"] for v in rob.values() if v.get("cell_flips_share_1")
               is not None]
        med = [v["linf_radius"]["median"] for v in rob.values() if v.get("linf_radius")]
        if one and med:
            out.append(
                f"- Robustness: one occupancy-cell flip changes the action in {100 * min(one):.0f}"
                f"–{100 * max(one):.0f}% of the visited states, and the median L∞ radius of the "
                f"goal distance and angle is {min(med):.3g}–{max(med):.3g}: the trees' actions "
                "hinge on single cells, and on changes of the goal's distance (m) or angle (rad) "
                "of that size."
            )
    return out


def render(out: Path) -> Path:
    """Rewrite ``out/README.md`` from ``out/results.json`` (no trees are run)."""
    res = json.loads((out / "results.json").read_text(encoding="utf-8"))
    path = out / "README.md"
    path.write_text(_markdown(res), encoding="utf-8")
    return path


def main(argv: Sequence[str] | None = None) -> int:
    """``python -m msviper_gym.verify.study [--out DIR] [--episodes N] ...``."""
    parser = argparse.ArgumentParser(prog="python -m msviper_gym.verify.study",
                                     description=__doc__.split("\n\n")[0])
    parser.add_argument("--root", default=".", help="repository root (default: .)")
    parser.add_argument("--out", default="reports/verification", help="report folder")
    parser.add_argument("--spec", default="specs/indoor-safety.toml", help="spec file")
    parser.add_argument("--episodes", type=int, default=30,
                        help="held-out crowd episodes per tree (default 30)")
    parser.add_argument("--robustness-episodes", type=int, default=3,
                        help="crowd episodes whose states get certificates (default 3)")
    parser.add_argument("--render-only", action="store_true",
                        help="only rewrite README.md from the folder's results.json")
    args = parser.parse_args(argv)
    root = Path(args.root).resolve()
    if args.render_only:
        render(root / args.out)
        return 0
    run_study(root, root / args.out, spec_path=root / args.spec, episodes=args.episodes,
              robustness_episodes=args.robustness_episodes)
    return 0


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
