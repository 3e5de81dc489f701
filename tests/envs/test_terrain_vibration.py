"""The vibration fixes meet Terrain-v0: a tree fitted on the env's states is analysed through the
env's feature layout, and its vibration space is the env's V_b."""

from __future__ import annotations

import numpy as np
from sklearn.tree import DecisionTreeClassifier

from msviper_gym.envs.terrain import TerrainEnv
from msviper_gym.fixes.contract import DetectionContext
from msviper_gym.fixes.vibration import VibrationSpaceDetector, VibrationThresholdDetector
from msviper_gym.metrics import vibration_features, vibration_of_states
from msviper_gym.tree import DecisionTree


def _careful_driver(obs: np.ndarray, v_b: float) -> int:
    """Head for the goal; slow down (the reduced actions) while the body shakes."""
    angle = float(obs[1])
    if v_b > 0.6:
        return 6 if abs(angle) < 0.3 else (14 if angle > 0 else 13)
    return 2 if abs(angle) < 0.3 else (10 if angle > 0 else 9)


def test_detectors_find_the_env_vibration_space_in_a_fitted_tree() -> None:
    env = TerrainEnv("washboard")
    feats = vibration_features(env.feature_layout)
    states, actions = [], []
    for seed in range(3):
        obs, info = env.reset(seed=seed)
        for _ in range(120):
            action = _careful_driver(obs, info["vibration"])
            states.append(obs)
            actions.append(action)
            obs, _, terminated, truncated, info = env.step(action)
            if terminated or truncated:
                break
    env.close()
    x, y = np.asarray(states), np.asarray(actions)
    assert len(set(y.tolist()) & {6, 13, 14}) > 0  # the shaking happened
    assert vibration_of_states(x, feats).max() > 0.6  # V_b of the states, as the env reported it
    cart = DecisionTreeClassifier(max_depth=5, random_state=0).fit(x, y)
    tree = DecisionTree.from_sklearn(
        cart, feature_names=env.feature_layout.names, layout=env.feature_layout.to_list()
    )
    context = DetectionContext.for_tree(tree)
    threshold = VibrationThresholdDetector().detect(context)
    assert threshold.summary["vibration_features"] == [env.feature_layout[i].name for i in feats.indices]
    assert threshold.items, "a tree imitating a vibration-aware driver splits on roll/pitch rates"
    assert all(item.evidence["feature_name"].split("[")[0] in ("roll_rate", "pitch_rate") for item in threshold.items)
    space = VibrationSpaceDetector().detect(DetectionContext.for_tree(tree, options={"threshold": 0.6}))
    assert space.items  # some node's box meets the surface of {V_b <= 0.6}
