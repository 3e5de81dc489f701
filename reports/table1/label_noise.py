"""How well can a CART follow an expert's deterministic actions at all?

Run from the repository root::

    .venv/bin/python reports/table1/label_noise.py                        # the shipped expert
    .venv/bin/python reports/table1/label_noise.py experts/indoor-standard/expert.zip

It collects 60 expert episodes of the final stage (seeds 777, 778, ...) in the expert's own
action set (its manifest's env kwargs), measures how decided the expert is (its action
probabilities), and fits CART on the first half of the states, scoring agreement with the
expert's actions on the second half, beside the majority-action baseline (always predicting the
first half's most common action).
"""

import json
import sys
from pathlib import Path

import numpy as np
from sklearn.tree import DecisionTreeClassifier

from msviper_gym.actions import EXPANDED_ACTIONS
from msviper_gym.experts import load_expert
from msviper_gym.rollouts import GymEnvFactory, collect

path = Path(sys.argv[1] if len(sys.argv) > 1 else "experts/indoor/expert.zip")
manifest = path.with_name("manifest.json")
env_kwargs = json.loads(manifest.read_text()).get("env_kwargs") or {} if manifest.is_file() else {}
expert = load_expert(path)
factory = GymEnvFactory("MSViper/Indoor-v0", **env_kwargs)
data = collect(expert, factory, "crowd", n_trajectories=60, max_steps=800, seed=777)
X, y = data.obs, data.labels
n_actions = int(expert.log_probs(X[:1]).shape[1])
probs = np.sort(np.exp(expert.log_probs(X)), axis=1)
gap = probs[:, -1] - probs[:, -2]
print(f"expert {path} ({n_actions} actions, env kwargs {env_kwargs})")
print(f"states {len(y)}; expert actions used: {np.bincount(y, minlength=n_actions).tolist()}")
print(f"expert max probability: mean {probs[:, -1].mean():.3f}, median {np.median(probs[:, -1]):.3f}")
print(f"share of states whose top-2 probabilities differ by < 0.1: {(gap < 0.1).mean():.3f}")
print(f"share of states whose top-2 probabilities differ by < 0.2: {(gap < 0.2).mean():.3f}")
half = len(y) // 2
majority = np.bincount(y[:half]).argmax()
print(f"majority-action baseline (action {majority}): held-out agreement "
      f"{(y[half:] == majority).mean():.3f}")
for depth, leaves in ((None, None), (16, None), (8, None), (None, 128)):
    cart = DecisionTreeClassifier(max_depth=depth, max_leaf_nodes=leaves, random_state=0)
    cart.fit(X[:half], y[:half])
    agree = (cart.predict(X[half:]) == y[half:]).mean()
    print(f"CART max_depth={depth} max_leaf_nodes={leaves}: {cart.tree_.node_count} nodes, "
          f"held-out agreement {agree:.3f}")
turn = np.sign(EXPANDED_ACTIONS.fractions[y, 1]).astype(int)
cart = DecisionTreeClassifier(random_state=0).fit(X[:half], turn[:half])
agree = (cart.predict(X[half:]) == turn[half:]).mean()
print(f"labels reduced to turn direction: {cart.tree_.node_count} nodes, held-out agreement "
      f"{agree:.3f} (majority direction {(turn[half:] == np.bincount(turn[:half] + 1).argmax() - 1).mean():.3f})")
