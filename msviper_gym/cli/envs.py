"""``msviper envs list`` and ``msviper envs show``: what the registry holds, and what an env looks like.

``list`` prints every env of ``registry.toml`` with its scenarios, curriculum and spaces.
``show`` runs one episode (a random policy, or a tree / SB3 policy file) and writes it as an
animated GIF or a PNG strip of frames, drawn by the env's ``rgb_array`` renderer.
"""

from __future__ import annotations

import argparse
import os
import tempfile
from pathlib import Path
from typing import Any

import numpy as np

from msviper_gym.errors import MsviperError, unknown_name_message

__all__ = ["CliEnvsError", "register", "rollout_frames", "write_frames"]

_FORMATS = (".gif", ".png")


class CliEnvsError(MsviperError, ValueError):
    """Bad arguments to ``msviper envs``."""


def register(subparsers: Any) -> None:
    """Add ``msviper envs list`` and ``msviper envs show``."""
    parser = subparsers.add_parser("envs", help="list the registered envs, or render a rollout")
    sub = parser.add_subparsers(dest="envs_command", metavar="ACTION", required=True)

    listing = sub.add_parser("list", help="ids, scenarios, curriculum and spaces of every env")
    listing.set_defaults(func=_run_list)

    show = sub.add_parser(
        "show",
        help="render one episode as a GIF or a PNG strip",
        description="Run one episode of ENV in a scenario and write its frames.",
    )
    show.add_argument("env", metavar="ID", help="registered env id, e.g. MSViper/Indoor-v0")
    show.add_argument("--scenario", default=None, help="scenario name (default: the env's)")
    show.add_argument(
        "--policy", default=None, help="a tree .json or an SB3 .zip (default: random actions)"
    )
    show.add_argument(
        "--trust-pickle",
        action="store_true",
        help="allow unpickling an SB3 --policy .zip, which runs any code it holds (by default it "
        "is read without unpickling); only for files you trust as code",
    )
    show.add_argument("--seed", type=int, default=0)
    show.add_argument("--steps", type=int, default=300, help="at most this many steps (300)")
    show.add_argument("--every", type=int, default=5, help="keep every k-th frame (5)")
    show.add_argument("--size", type=int, default=400, help="frame size in pixels (400)")
    show.add_argument(
        "-o", "--out", default="rollout.gif", help="output .gif (animated) or .png (strip)"
    )
    show.set_defaults(func=_run_show)


# ---------------------------------------------------------------------------- list
def _run_list(args: argparse.Namespace) -> int:
    import gymnasium as gym

    from msviper_gym.registration import load_registry

    for record in load_registry():
        env = gym.make(record.id)
        try:
            scenarios = getattr(env.unwrapped, "scenarios", None)
            print(record.id)
            print(f"  entry point     {record.entry_point}")
            if record.vector_entry_point:
                print(f"  vector          {record.vector_entry_point}")
            print(f"  observation     {_space(env.observation_space)}")
            print(f"  actions         {_space(env.action_space)}")
            print(f"  max steps       {env.spec.max_episode_steps if env.spec else '-'}")
            if scenarios is not None:
                print(f"  scenarios       {', '.join(scenarios.names)}")
                print(f"  curriculum      {' -> '.join(scenarios.curriculum)}")
                if getattr(scenarios, "stress", ()):
                    print(f"  stress          {', '.join(scenarios.stress)}")
            if record.notes:
                print(f"  notes           {record.notes}")
        finally:
            env.close()
    return 0


def _space(space: Any) -> str:
    shape = getattr(space, "shape", None)
    if getattr(space, "n", None) is not None:
        return f"Discrete({space.n})"
    return f"{type(space).__name__}{tuple(shape) if shape is not None else ''}"


# ---------------------------------------------------------------------------- show
def rollout_frames(
    env_id: str,
    *,
    scenario: str | None = None,
    policy: Any = None,
    seed: int = 0,
    steps: int = 300,
    every: int = 5,
    size: int = 400,
) -> tuple[list[np.ndarray], dict[str, Any]]:
    """Run one episode and return every ``every``-th rendered frame plus the final ``info``.

    ``policy`` is anything with ``predict(obs)`` returning an action (a TreePolicy, a
    DecisionTree, an expert with ``act``) or ``None`` for random actions.
    """
    import gymnasium as gym

    if steps < 1 or every < 1:
        raise CliEnvsError(f"--steps and --every must be >= 1, got {steps} and {every}")
    kwargs: dict[str, Any] = {"render_mode": "rgb_array"}
    if scenario is not None:
        kwargs["scenario"] = scenario
    try:
        env = gym.make(env_id, **kwargs, render_size=size)
    except TypeError:  # an env without a render_size option
        env = gym.make(env_id, **kwargs)
    act = _actor(policy, env)
    obs, info = env.reset(seed=seed)
    env.action_space.seed(seed)
    frames = [env.render()]
    for t in range(steps):
        obs, _, terminated, truncated, info = env.step(act(obs))
        if (t + 1) % every == 0 or terminated or truncated:
            frames.append(env.render())
        if terminated or truncated:
            break
    env.close()
    return [np.asarray(f) for f in frames if f is not None], dict(info)


def _actor(policy: Any, env: Any):
    if policy is None:
        return lambda obs: env.action_space.sample()
    if hasattr(policy, "act"):  # an Expert: batched act
        return lambda obs: int(policy.act(np.asarray(obs)[None])[0])
    if hasattr(policy, "predict_one"):  # a DecisionTree
        return lambda obs: policy.predict_one(np.asarray(obs))
    return lambda obs: int(np.asarray(policy.predict(obs, deterministic=True)[0]))


def write_frames(frames: list[np.ndarray], path: str | os.PathLike[str], *, fps: int = 10) -> Path:
    """Write frames as an animated GIF or, for ``.png``, a horizontal strip (at most 8 frames).

    The file is written to a temporary name beside ``path`` and renamed, so a failure never
    leaves a half-written file.
    """
    from PIL import Image

    path = Path(path)
    if path.suffix.lower() not in _FORMATS:
        raise CliEnvsError(
            unknown_name_message("output suffix", path.suffix, _FORMATS, context=f"(of {str(path)!r})")
        )
    if not frames:
        raise CliEnvsError("the env rendered no frames (is rgb_array rendering supported?)")
    images = [Image.fromarray(np.ascontiguousarray(f, dtype=np.uint8)) for f in frames]
    directory = path.parent if str(path.parent) else Path(".")
    if not directory.is_dir():
        raise CliEnvsError(f"output directory {str(directory)!r} does not exist")
    fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", suffix=path.suffix, dir=directory)
    os.close(fd)
    try:
        if path.suffix.lower() == ".gif":
            images[0].save(
                tmp,
                format="GIF",
                save_all=True,
                append_images=images[1:],
                duration=int(1000 / fps),
                loop=0,
            )
        else:
            pick = np.linspace(0, len(images) - 1, num=min(8, len(images))).round().astype(int)
            chosen = [images[i] for i in pick]
            strip = Image.new(
                "RGB", (sum(im.width for im in chosen), max(im.height for im in chosen))
            )
            x = 0
            for im in chosen:
                strip.paste(im, (x, 0))
                x += im.width
            strip.save(tmp, format="PNG")
        os.chmod(tmp, 0o644)
        os.replace(tmp, path)
    except BaseException:
        Path(tmp).unlink(missing_ok=True)
        raise
    return path


def _check_writable(path: Path) -> None:
    """Fail in one line, before any work, when ``path`` cannot be written."""
    folder = path.parent if str(path.parent) else Path(".")
    if path.is_dir():
        raise CliEnvsError(f"--out {str(path)!r} is a folder; expected a .gif or .png file name")
    if not folder.is_dir():
        raise CliEnvsError(f"--out {str(path)!r}: folder {str(folder)!r} does not exist")
    if not os.access(folder, os.W_OK | os.X_OK) or (
        path.exists() and not os.access(path, os.W_OK)
    ):
        raise CliEnvsError(f"--out {str(path)!r}: not writable")


def _run_show(args: argparse.Namespace) -> int:
    import gymnasium as gym

    if args.env not in gym.registry:
        known = sorted(k for k in gym.registry if k.startswith("MSViper/"))
        raise CliEnvsError(unknown_name_message("env id", args.env, known))
    out = Path(args.out)
    if out.suffix.lower() not in _FORMATS:
        raise CliEnvsError(f"--out must end in .gif or .png, got {args.out!r}")
    _check_writable(out)  # before the episode is run, not after
    policy = None
    if args.policy is not None:
        from msviper_gym.experts import load_policy

        policy = load_policy(args.policy, trust=args.trust_pickle)
    frames, info = rollout_frames(
        args.env,
        scenario=args.scenario,
        policy=policy,
        seed=args.seed,
        steps=args.steps,
        every=args.every,
        size=args.size,
    )
    write_frames(frames, out)
    outcome = next(
        (k for k in ("is_success", "collision", "timeout") if info.get(k)), "still running"
    )
    print(f"wrote {out} ({len(frames)} frames; episode end: {outcome})")
    return 0
