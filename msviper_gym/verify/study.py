"""The verification study: the shipped spec on the committed trees, repaired and measured.

``python -m msviper_gym.verify.study --out reports/verification`` regenerates
``reports/verification/README.md``, ``results.json`` and the robustness plot from the trees in
the repository:

1. **Verify** ``specs/indoor-safety.toml`` on every tree of ``reports/table1/trees``,
   ``reports/table1_depth16/trees`` and ``reports/table2/trees`` (original and fixed): per
   property, holds or not, and how many leaves violate it of those whose box meets its region.
2. **Repair** the Table I trees with ``verified-repair`` (:func:`repair_tree`), re-verify
   (every property must then be proved), and count N+.
3. **Measure** original and repaired trees on held-out ``crowd`` episodes with
   :func:`msviper_gym.evaluation.evaluate` (seeds of the ``TEST`` range, at an offset that no
   other experiment uses: ``TEST.block(seed, n, offset=800)``).
4. **Robustness**: certificates (:mod:`msviper_gym.verify.robustness`) of the seed-0 Table I
   trees, original and repaired, on the states a few ``crowd`` episodes of the first MSVIPER
   tree (else the first Table I tree) visit.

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
from msviper_gym.verify.repair import repair_tree
from msviper_gym.verify.robustness import certify_states, plot_robustness

__all__ = ["SEED_OFFSET", "main", "render", "run_study"]

#: Offset of the study's evaluation episodes within each seed's block of the TEST range (Table I
#: uses offsets 0.., the demo's fixes 500..).
SEED_OFFSET = 800
ENV_ID = "MSViper/Indoor-v0"
COMMAND = "python -m msviper_gym.verify.study --out reports/verification"
_TREE_DIRS = ("reports/table1/trees", "reports/table1_depth16/trees", "reports/table2/trees")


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


def _trees(root: Path) -> list[tuple[str, str, str]]:
    """``(group, name, file)`` of every committed tree: the working tree's files, or, for a
    folder missing or empty there (being regenerated), the files committed at ``HEAD``
    (``git:PATH``)."""
    import subprocess

    out = []
    for d in _TREE_DIRS:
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
            out.append((d.split("/")[1], name, f))
    return out


def _open(root: Path, file: str) -> DecisionTree:
    return _load((root, file)) if file.startswith("git:") else _load(root / file)


def _method(name: str) -> tuple[int | None, str]:
    m = re.match(r"seed(\d+)-(\w+)$", name)
    return (int(m.group(1)), m.group(2)) if m else (None, name)


def _metrics(tree: DecisionTree, n: int, seed: int) -> dict[str, Any]:
    from msviper_gym.evaluation import evaluate
    from msviper_gym.seeds import TEST

    seeds = TEST.block(seed, n, offset=SEED_OFFSET)
    s = evaluate(tree, ENV_ID, "crowd", n, seeds[0]).summary
    return {k: s.get(k) for k in ("success_rate", "collision_rate", "timeout_rate",
                                  "freezing_rate", "reward_per_timestep")} | {
        "seeds": [seeds[0], seeds[-1]]}


def _states(tree: DecisionTree, n: int, seed: int) -> np.ndarray:
    from msviper_gym.rollouts import RolloutEngine, as_actor, as_env_factory
    from msviper_gym.seeds import TEST

    seeds = list(TEST.block(seed, n, offset=SEED_OFFSET + 100))
    engine = RolloutEngine("inprocess")
    try:
        eps = engine.run(as_actor(tree), as_env_factory(ENV_ID), "crowd", seeds, 400,
                         env_seed=seeds[0], record_obs=True)
    finally:
        engine.close()
    return np.concatenate([np.asarray(e.obs, dtype=np.float32) for e in eps])


def run_study(
    root: Path, out: Path, *, spec_path: Path, episodes: int = 20, robustness_episodes: int = 3,
    repair_groups: Sequence[str] = ("table1",), log: Any = print,
) -> dict[str, Any]:
    """Run the study (module docstring) and return the results (also written to ``out``)."""
    spec = load_spec(spec_path)
    rows: list[dict[str, Any]] = []
    repaired: dict[str, DecisionTree] = {}
    originals: dict[str, DecisionTree] = {}
    for group, name, file in _trees(root):
        try:
            tree = _open(root, file)
        except (OSError, ValueError) as exc:  # a file removed or rewritten meanwhile
            log(f"{group}/{name}: skipped, cannot read {file}: {exc}")
            continue
        compiled = compile_for_tree(tree, spec)
        t0 = time.perf_counter()
        res = verify(tree, compiled, max_witnesses=1)
        row: dict[str, Any] = {
            "group": group, "tree": name, "file": file,
            "leaves": tree.n_leaves, "nodes": tree.n_nodes, "verify_s": time.perf_counter() - t0,
            "properties": {
                r.name: {"status": r.status, "violating": len(r.violating), "meeting": r.meeting,
                         "undecided": len(r.undecided)} for r in res
            },
        }
        if group in repair_groups:
            fixed = tree.copy()
            t0 = time.perf_counter()
            rep = repair_tree(fixed, compiled)
            row["repair"] = {
                "n_plus": rep.n_plus, "nodes_after": fixed.n_nodes, "leaves_after": fixed.n_leaves,
                "leaves_edited": len({e["leaf"] for e in rep.edits}), "rounds": rep.rounds,
                "all_hold_after": rep.after.all_hold, "seconds": time.perf_counter() - t0,
            }
            repaired[name] = fixed
            originals[name] = tree
        log(f"{group}/{name}: {res.counts()}" + (
            f", repaired with N+={row['repair']['n_plus']}" if "repair" in row else ""))
        rows.append(row)
        _checkpoint(out, rows)
    # held-out crowd episodes, before and after the repair
    for row in rows:
        if row["tree"] in repaired and row["group"] in repair_groups:
            seed, _ = _method(row["tree"])
            tree = originals[row["tree"]]
            row["crowd_before"] = _metrics(tree, episodes, seed or 0)
            row["crowd_after"] = _metrics(repaired[row["tree"]], episodes, seed or 0)
            log(f"crowd {row['tree']}: success {row['crowd_before']['success_rate']} -> "
                f"{row['crowd_after']['success_rate']}, collisions "
                f"{row['crowd_before']['collision_rate']} -> {row['crowd_after']['collision_rate']}")
            _checkpoint(out, rows)
    # robustness on states visited by the first MSVIPER tree
    robust: dict[str, Any] = {}
    table1 = [r for r in rows if r["group"] == "table1"]
    source = next((r for r in table1 if _method(r["tree"])[1] == "msviper"),
                  table1[0] if table1 else None)
    if source is not None and robustness_episodes > 0:
        X = _states(originals.get(source["tree"]) or _open(root, source["file"]),
                    robustness_episodes, 0)
        summaries = {}
        for r in table1:
            if _method(r["tree"])[0] != 0:
                continue
            s = certify_states(originals.get(r["tree"]) or _open(root, r["file"]), X)
            summaries[r["tree"]] = s
            robust[r["tree"]] = s.to_dict()
            if r["tree"] in repaired:
                s2 = certify_states(repaired[r["tree"]], X)
                summaries[r["tree"] + " (repaired)"] = s2
                robust[r["tree"] + " (repaired)"] = s2.to_dict()
        out.mkdir(parents=True, exist_ok=True)
        plot_robustness(summaries, out / "robustness.png",
                        title=f"Robustness on {X.shape[0]} states of {robustness_episodes} crowd "
                              f"episodes ({source['tree']})")
        robust["_states"] = {"n": int(X.shape[0]), "source_tree": source["tree"],
                             "episodes": robustness_episodes}
    results = {
        "command": COMMAND, "spec": str(spec_path.relative_to(root)),
        "properties": [{"name": p.name, "description": p.description, "claim": p.claim.kind,
                        "actions": list(p.claim.actions)} for p in spec.properties],
        "env": ENV_ID, "scenario": "crowd", "episodes": episodes, "seed_offset": SEED_OFFSET,
        "trees": rows, "robustness": robust,
    }
    out.mkdir(parents=True, exist_ok=True)
    (out / "results.json").write_text(json.dumps(_clean(results), indent=2) + "\n",
                                      encoding="utf-8")
    (out / "README.md").write_text(_markdown(results), encoding="utf-8")
    (out / "partial.json").unlink(missing_ok=True)
    return results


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


def _markdown(res: dict[str, Any]) -> str:
    props = [p["name"] for p in res["properties"]]
    short = {p: f"P{k + 1}" for k, p in enumerate(props)}
    rows = res["trees"]
    L = [
        "# Verification of the committed trees",
        "",
        "Regenerate this report (and `results.json`, `robustness.png`) with",
        "",
        f"    {res['command']}",
        "",
        f"The spec is `{res['spec']}`; each property is decided exactly on the trees' leaf boxes "
        "(the turning-circle property, which has a linear constraint, by HiGHS). A property "
        "*holds* only with a proof; a violated one lists every violating leaf, each with a "
        "witness observation checked by running the tree on it.",
        "",
        "## The properties",
        "",
        "| | property | claim | meaning |",
        "|---|---|---|---|",
    ]
    for p in res["properties"]:
        L.append(f"| {short[p['name']]} | `{p['name']}` | {p['claim']} "
                 f"{', '.join(map(str, p['actions']))} | {p['description']} |")
    L += ["", "## Which properties hold", "",
          "Each cell: **holds**, or violating leaves / leaves whose box meets the region.", ""]
    for group in dict.fromkeys(r["group"] for r in rows):
        L += [f"### {group}", "", "| tree | leaves | " + " | ".join(short[p] for p in props)
              + " |", "|---|---:|" + "---|" * len(props)]
        for r in (x for x in rows if x["group"] == group):
            cells = []
            for p in props:
                q = r["properties"][p]
                if q["status"] == "holds":
                    cells.append("**holds**")
                elif q["status"] == "unknown":
                    cells.append(f"unknown ({q['undecided']})")
                else:
                    cells.append(f"{q['violating']} / {q['meeting']}")
            L.append(f"| {r['tree']} | {r['leaves']} | " + " | ".join(cells) + " |")
        L.append("")
    # summary by method
    L += ["### By method (Table I trees, all seeds)", "", "| method | " + " | ".join(
        short[p] for p in props) + " | share of leaves violating P1 |", "|---|" + "---|" * (
        len(props) + 1)]
    t1 = [r for r in rows if r["group"] == "table1"]
    for method in dict.fromkeys(_method(r["tree"])[1] for r in t1):
        rs = [r for r in t1 if _method(r["tree"])[1] == method]
        held = [sum(r["properties"][p]["status"] == "holds" for r in rs) for p in props]
        share = np.mean([r["properties"][props[0]]["violating"] / max(r["leaves"], 1)
                         for r in rs])
        L.append(f"| {method} | " + " | ".join(f"{h}/{len(rs)} hold" for h in held)
                 + f" | {100 * share:.0f}% |")
    L.append("")
    rep = [r for r in rows if "repair" in r]
    if rep:
        L += ["## Repair (`verified-repair`) and what it does in `crowd`", "",
              f"Held-out `crowd` episodes: {res['episodes']} per tree, the same seeds before and "
              f"after (TEST range, offset {res['seed_offset']}).", "",
              "| tree | nodes | N+ | leaf edits | rounds | all proved after | success before → "
              "after | collisions before → after | timeouts before → after |",
              "|---|---:|---:|---:|---:|---|---|---|---|"]
        for r in rep:
            b, a = r.get("crowd_before") or {}, r.get("crowd_after") or {}
            L.append(
                f"| {r['tree']} | {r['nodes']} → {r['repair']['nodes_after']} | "
                f"{r['repair']['n_plus']} | {r['repair']['leaves_edited']} | "
                f"{r['repair']['rounds']} | {r['repair']['all_hold_after']} | "
                f"{_fmt(b.get('success_rate'), True)} → {_fmt(a.get('success_rate'), True)} | "
                f"{_fmt(b.get('collision_rate'), True)} → {_fmt(a.get('collision_rate'), True)} | "
                f"{_fmt(b.get('timeout_rate'), True)} → {_fmt(a.get('timeout_rate'), True)} |")
        L.append("")
    rob = {k: v for k, v in res.get("robustness", {}).items() if not k.startswith("_")}
    if rob:
        meta = res["robustness"]["_states"]
        L += ["## Robustness", "",
              f"Certificates on the {meta['n']} states that {meta['episodes']} `crowd` episodes "
              f"of `{meta['source_tree']}` visit: the L∞ radius of the goal distance and angle "
              "(cells and previous action fixed) and the fewest occupancy-cell flips (the rest "
              "fixed) under which each tree's action can change — exact, from the leaf boxes.",
              "", "![robustness](robustness.png)", "",
              "| tree | median L∞ radius | states changed by 1 flip | median flips | never "
              "changed by flips |", "|---|---:|---:|---:|---:|"]
        for k, v in rob.items():
            lr, cf = v.get("linf_radius") or {}, v.get("cell_flips") or {}
            L.append(f"| {k} | {_fmt(lr.get('median'))} | {_fmt(v.get('cell_flips_share_1'), True)}"
                     f" | {_fmt(cf.get('median'))} | {v.get('cell_flips_never')} |")
        L.append("")
    L += ["## Findings", "", *_findings(res, props, short), ""]
    return "\n".join(L)


def _findings(res: dict[str, Any], props: list[str], short: dict[str, str]) -> list[str]:
    rows = res["trees"]
    out = []
    for p in props:
        held = [r["tree"] if r["group"] == "table1" else f"{r['group']}/{r['tree']}"
                for r in rows if r["properties"][p]["status"] == "holds"]
        frac = [r["properties"][p]["violating"] / max(r["properties"][p]["meeting"], 1)
                for r in rows if r["properties"][p]["status"] != "holds"]
        out.append(
            f"- {short[p]} `{p}` holds for {len(held)} of {len(rows)} trees"
            + (f" ({', '.join(held[:8])}{', ...' if len(held) > 8 else ''})" if held else "")
            + (f"; where it fails, a median {100 * float(np.median(frac)):.1f}% of the leaves "
               "meeting its region break it ("
               f"{min(r['properties'][p]['violating'] for r in rows if r['properties'][p]['status'] != 'holds')}"
               " leaf or more)" if frac else "") + "."
        )
    rep = [r for r in rows if "repair" in r]
    if rep:
        ratio = [r["repair"]["n_plus"] / max(r["nodes"], 1) for r in rep]
        ok = all(r["repair"]["all_hold_after"] for r in rep)
        out.append(
            f"- The repair proves every property on {'all' if ok else 'not all'} {len(rep)} "
            f"repaired trees; its cost is N+ = {min(r['repair']['n_plus'] for r in rep)} to "
            f"{max(r['repair']['n_plus'] for r in rep)} (median {100 * float(np.median(ratio)):.0f}% "
            "of the tree's nodes): the trees hardly ever test the cells these properties are "
            "about, so most leaves must be split on them."
        )
        deltas = [(r["crowd_after"]["success_rate"] - r["crowd_before"]["success_rate"],
                   r["crowd_after"]["collision_rate"] - r["crowd_before"]["collision_rate"])
                  for r in rep if r.get("crowd_before") and r.get("crowd_after")
                  and r["crowd_before"]["success_rate"] is not None]
        if deltas:
            ds = np.array(deltas)
            out.append(
                f"- In `crowd` ({res['episodes']} held-out episodes per tree) the repair changes "
                f"success by {100 * ds[:, 0].mean():+.0f} points and collisions by "
                f"{100 * ds[:, 1].mean():+.0f} points on average (per tree in the table above; "
                f"with {res['episodes']} episodes a difference of one episode is "
                f"{100 / res['episodes']:.0f} points)."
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
                "hinge on single cells, and on changes of the goal's distance (m) or angle (rad) of "
                "that size."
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
    parser.add_argument("--episodes", type=int, default=20,
                        help="held-out crowd episodes per tree (default 20)")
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
