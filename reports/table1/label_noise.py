"""Why our distilled trees are large: how well can a CART follow the shipped expert at all?

Run from the repository root: ``.venv/bin/python reports/table1/label_noise.py``. It collects 60
expert episodes of the final stage (seeds 777, 778, ...), measures how decided the expert is (its
action probabilities), and fits CART on the first half of the states, scoring agreement with the
expert's actions on the second half.
"""

import numpy as np
from sklearn.tree import DecisionTreeClassifier

from msviper_gym.actions import EXPANDED_ACTIONS
from msviper_gym.experts import load_expert
from msviper_gym.rollouts import collect

expert = load_expert("experts/indoor/expert.zip")
data = collect(expert, "MSViper/Indoor-v0", "crowd", n_trajectories=60, max_steps=800, seed=777)
X, y = data.obs, data.labels
probs = np.sort(np.exp(expert.log_probs(X)), axis=1)
gap = probs[:, -1] - probs[:, -2]
print(f"states {len(y)}; expert actions used: {np.bincount(y, minlength=15).tolist()}")
print(f"expert max probability: mean {probs[:, -1].mean():.3f}, median {np.median(probs[:, -1]):.3f}")
print(f"share of states whose top-2 probabilities differ by < 0.1: {(gap < 0.1).mean():.3f}")
print(f"share of states whose top-2 probabilities differ by < 0.2: {(gap < 0.2).mean():.3f}")
half = len(y) // 2
for depth in (None, 16, 8):
    cart = DecisionTreeClassifier(max_depth=depth, random_state=0).fit(X[:half], y[:half])
    agree = (cart.predict(X[half:]) == y[half:]).mean()
    print(f"CART max_depth={depth}: {cart.tree_.node_count} nodes, held-out agreement {agree:.3f}")
turn = np.sign(EXPANDED_ACTIONS.fractions[y, 1]).astype(int)
cart = DecisionTreeClassifier(random_state=0).fit(X[:half], turn[:half])
agree = (cart.predict(X[half:]) == turn[half:]).mean()
print(f"labels reduced to turn direction: {cart.tree_.node_count} nodes, held-out agreement {agree:.3f}")
