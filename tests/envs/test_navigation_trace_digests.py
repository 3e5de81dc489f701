"""Seeded rollouts of FindFollow-v0 and Indoor-v0 reproduce recorded digests bit for bit.

A speed-up of the env code or of the kernels the two families share (lidar ray cast, social
force, collision, the detector, the grid features) must not change a single result. Each case
below runs a short seeded rollout with seeded random actions (resets included: random actions
collide often) and hashes, step by step, everything an agent or a test can see: the 213
features, the raw ``scan``/``goal``/``prev_action`` arrays of the simulation, the reward, both
flags and every info entry, and, at each reset, the world's segments and people. The digests
(one SHA-256 prefix per chunk of steps, so a failure names the first chunk that differs) were
recorded with the code before the FindFollow speed work; ``REFERENCE`` is the expected value.

To re-record after a deliberate behaviour change (never to make a speed-up pass), run
``python tests/envs/test_navigation_trace_digests.py`` and paste its output over ``REFERENCE``.

The digests pin exact floating-point results, so they hold for this project's pinned numpy /
numba on x86-64 Linux (the CI machine); another platform's libm may round ``exp``/``atan2``
differently in the last bit.
"""

from __future__ import annotations

import hashlib
from typing import Any

import numpy as np
import pytest

import msviper_gym  # noqa: F401  (registers the ids)

CHUNK = 50

#: (family, scenario, mode): ``single`` = one env for ``STEPS`` steps, ``vector`` = a batch.
CASES = [
    ("findfollow", "exit", "single"),
    ("findfollow", "find", "single"),
    ("findfollow", "follow", "single"),
    ("findfollow", "mixed", "vector"),
    ("indoor", "empty", "single"),
    ("indoor", "static", "single"),
    ("indoor", "pedestrians", "single"),
    ("indoor", "crowd", "single"),
    ("indoor", "blockade", "single"),
    ("indoor", "doorway", "single"),
    ("indoor", "mixed", "vector"),
]
STEPS = {"single": 300, "vector": 150}
VECTOR_SCENARIOS = {
    "findfollow": ["exit", "find", "follow", "follow", "find", "exit", "follow", "find"],
    "indoor": ["empty", "static", "pedestrians", "crowd", "blockade", "doorway", "crowd", "pedestrians"],
}


def _feed(h: Any, value: Any) -> None:
    """Hash ``value`` exactly (arrays by dtype, shape and bytes; scalars by repr)."""
    if isinstance(value, dict):
        for key in sorted(value):
            h.update(key.encode())
            _feed(h, value[key])
    elif isinstance(value, np.ndarray):
        if value.dtype == object:
            h.update(repr(value.tolist()).encode())
        else:
            h.update(f"{value.dtype}{value.shape}".encode())
            h.update(np.ascontiguousarray(value).tobytes())
    elif isinstance(value, (float, np.floating)):
        h.update(np.float64(value).tobytes())
    else:
        h.update(repr(value).encode())


def _world(sim: Any, rows: range | list[int]) -> dict[str, np.ndarray]:
    w = sim.world
    out = {}
    for i in rows:
        s, p = int(w.n_segments[i]), int(w.n_peds[i])
        out[f"{i}"] = np.concatenate([w.segments[i, :s].ravel(), w.ped_pos[i, :p].ravel(),
                                      w.ped_radius[i, :p], w.ped_speed[i, :p], w.pose[i]])
    return out


def _raw(sim: Any) -> dict[str, np.ndarray]:
    return {"scan": sim.scan, "goal": sim.goal_obs, "prev_action": sim.prev_action}


def _make(family: str, scenario: str, mode: str) -> Any:
    if family == "findfollow":
        from msviper_gym.envs.findfollow import make_findfollow_env, make_findfollow_vector_env

        single, vector = make_findfollow_env, make_findfollow_vector_env
    else:
        from msviper_gym.envs.indoor import make_indoor_env, make_indoor_vector_env

        single, vector = make_indoor_env, make_indoor_vector_env
    if mode == "single":
        return single(scenario=scenario)
    return vector(len(VECTOR_SCENARIOS[family]))


def rollout_digests(family: str, scenario: str, mode: str) -> list[str]:
    """One 16-hex-digit digest per ``CHUNK`` steps of the seeded rollout of one case."""
    env = _make(family, scenario, mode)
    sim = env.unwrapped.sim
    steps = STEPS[mode]
    seed = 1234
    digests = []
    h = hashlib.sha256()
    if mode == "single":
        actions = np.random.default_rng(seed).integers(0, env.action_space.n, size=steps)
        obs, info = env.reset(seed=seed)
        _feed(h, {"obs": obs, "raw": _raw(sim), "info": info, "world": _world(sim, [0])})
        for t in range(steps):
            obs, reward, terminated, truncated, info = env.step(int(actions[t]))
            _feed(h, {"obs": obs, "raw": _raw(sim), "reward": reward, "terminated": terminated,
                      "truncated": truncated, "info": info})
            if terminated or truncated:
                obs, info = env.reset()
                _feed(h, {"obs": obs, "raw": _raw(sim), "info": info, "world": _world(sim, [0])})
            if (t + 1) % CHUNK == 0:
                digests.append(h.hexdigest()[:16])
    else:
        names = VECTOR_SCENARIOS[family]
        n = len(names)
        actions = np.random.default_rng(seed).integers(0, env.single_action_space.n, size=(steps, n))
        obs, info = env.reset(seed=seed, options={"scenario": names})
        _feed(h, {"obs": obs, "raw": _raw(sim), "info": info, "world": _world(sim, range(n))})
        ended = np.zeros(n, dtype=bool)
        for t in range(steps):
            obs, reward, terminated, truncated, info = env.step(actions[t])
            fresh = np.flatnonzero(ended).tolist()  # autoreset this step: a new world
            _feed(h, {"obs": obs, "raw": _raw(sim), "reward": reward, "terminated": terminated,
                      "truncated": truncated, "info": info, "world": _world(sim, fresh)})
            ended = terminated | truncated
            if (t + 1) % CHUNK == 0:
                digests.append(h.hexdigest()[:16])
    env.close()
    return digests


REFERENCE: dict[str, list[str]] = {
    "findfollow/exit/single": ['6296428297a90d1e', 'c2854c3849aad564', '9c3a8ec2f1eaf276', '1e8fdfe0e0adfca9', 'e0539df5fbbc8d12', '6cbff008dc3aba28'],
    "findfollow/find/single": ['e739cfa8d128f119', '437642a06e4c5678', 'f1d0d3c651d4fd9d', '2cab24f4ea1475e5', '06ec0899096e24b0', '1458891b80782a89'],
    "findfollow/follow/single": ['e8ce842a0a87b787', 'f3f0f8ed201905fc', 'e8aac578268861f3', '44f1264eb1b9e1d1', '787d807cbff74f35', 'ae0521e21a6c282c'],
    "findfollow/mixed/vector": ['8e6da6ade3a88920', 'e7846790114497e8', 'adee64dfe4c2b1ac'],
    "indoor/empty/single": ['144e0819416e32be', 'dcb25f10903a7de5', '9a24933a6f95113f', '918036d87e4b69ae', '6b51521b6e7ef769', '745de74912938eb9'],
    "indoor/static/single": ['fb6a0d09f6426b3d', 'e00e1fdcde720c8d', 'ce67109487f9a058', '96dc1ceefa507b57', '97140c2a8c74795b', 'c00ed0498307ecc9'],
    "indoor/pedestrians/single": ['06b407cad1e671bf', '1956bb90eb188475', '14a3da861d36d953', '1fe807a99115f233', '1c7e029c1586bb24', 'c79ed92f0fbf2fce'],
    "indoor/crowd/single": ['6216b2cea4e48686', '7029ac67e5633737', 'f2d0627ffb5e46c2', 'd052cdc1fae0e81c', '16185c33b0f0c1de', '067f2cc93bd6e101'],
    "indoor/blockade/single": ['3475cd3ad86fac49', 'f1dd179e56df0b30', '7492c6328e6af8a7', '29e33980a35cb2fa', '94eaa3bd3c53e078', 'b00d5d48fbeb8be3'],
    "indoor/doorway/single": ['bf0abd16196f22b0', 'dc71842d5c0ed806', '22919838b01c188b', '0656241040a7848e', '282e2cbd341c0498', '25a9998c5c41a9f9'],
    "indoor/mixed/vector": ['006f13f7151004e4', 'efeaf5a2daabae03', 'e7ee309f646770dd'],
}


@pytest.mark.parametrize(("family", "scenario", "mode"), CASES,
                         ids=[f"{f}-{s}-{m}" for f, s, m in CASES])
def test_seeded_rollout_matches_recorded_digests(family: str, scenario: str, mode: str) -> None:
    key = f"{family}/{scenario}/{mode}"
    got = rollout_digests(family, scenario, mode)
    want = REFERENCE[key]
    for k, (a, b) in enumerate(zip(got, want, strict=True)):
        assert a == b, f"{key}: the rollout differs from the recording in steps {k * CHUNK}-{(k + 1) * CHUNK - 1}"


if __name__ == "__main__":  # print a fresh REFERENCE
    print("REFERENCE: dict[str, list[str]] = {")
    for f, s, m in CASES:
        print(f'    "{f}/{s}/{m}": {rollout_digests(f, s, m)!r},')
    print("}")
