"""The evaluation runner (msviper_gym.evaluation): evaluate() on toy envs, the runner's trials,
rows and recordings, and its identity with the five measurement loops it replaced.

Each ``legacy_*`` function below is a loop as it was written before the runner existed
(``evaluation.evaluate``, ``metrics.measure``, ``Distiller._trials``, Table II's ``_record``,
and the first pass of ``report.record_trajectory``), kept here as the reference: the runner's
rows, summaries and recordings must equal theirs exactly, on the Indoor env and on the
synthetic env of the plugin tests.
"""

from __future__ import annotations

from typing import ClassVar

import gymnasium as gym
import numpy as np
import pytest

import msviper_gym  # noqa: F401  (registers the envs)
from msviper_gym import evaluation, metrics
from msviper_gym.actions import STANDARD_ACTIONS
from msviper_gym.evaluation import (
    EvaluationError,
    Trial,
    evaluate,
    evaluate_trials,
    measure,
    measure_episodes,
    round_robin,
    trials_of,
)
from msviper_gym.metrics import (
    angular_fractions,
    episode_metrics,
    linear_fractions,
    oscillation_mask,
    summarize,
    vibration_features,
    vibration_of_states,
)
from msviper_gym.rollouts import (
    RolloutEngine,
    StudentActor,
    actor_rng,
    as_actor,
    as_env_factory,
    env_attr,
    env_horizon,
    probe_env,
)
from msviper_gym.testing import SyntheticNavEnv, synthetic_layout, synthetic_tree
from msviper_gym.tree import DecisionTree


def test_metric_names_stay_importable_from_their_old_homes() -> None:
    for name in ("angular_fractions", "episode_metrics", "oscillation_mask", "summarize",
                 "OSCILLATION_WINDOW"):
        assert getattr(evaluation, name) is getattr(metrics, name)
    assert metrics.measure is evaluation.measure


# ---------------------------------------------------------------------------- toy envs
class Corridor(gym.Env):
    """Forward actions move 0.5 towards the goal at 10, stop moves 1 back towards the wall at 0,
    turning on the spot does not move (see tests/test_rollouts.py)."""

    observation_space = gym.spaces.Box(-5.0, 15.0, (2,), np.float32)
    action_space = gym.spaces.Discrete(6)
    action_table = STANDARD_ACTIONS
    dt = 0.1

    def __init__(self, limit: int = 20, report_velocity: bool = True) -> None:
        self.limit, self.report_velocity = limit, report_velocity

    def reset(self, *, seed=None, options=None):
        super().reset(seed=seed)
        self.x, self.t = 3.0 + self.np_random.uniform(0, 1), 0
        return np.array([self.x, 0.0], np.float32), {}

    def step(self, action):
        lin, ang = STANDARD_ACTIONS.fractions[int(action)]
        self.x += 0.5 * lin if lin else (-1.0 if ang == 0 else 0.0)
        self.t += 1
        success, collision = self.x >= 10, self.x <= 0
        truncated = self.t >= self.limit and not (success or collision)
        info = {"is_success": success, "collision": collision, "timeout": truncated}
        if self.report_velocity:
            info["executed_velocity"] = np.array([0.5 * lin, 1.5 * ang])
        reward = 20.0 if success else (-20.0 if collision else 0.1 * lin)
        return np.array([self.x, self.t], np.float32), reward, success or collision, truncated, info


def make_corridor(scenario, seed):
    return Corridor(report_velocity=scenario != "no-velocity")


def constant(action):
    def policy(obs):
        return np.full(len(obs), action)

    return policy


def zigzag(obs):
    """Turn right three steps, left three, ...: oscillation by the authors' rule (time in obs)."""
    return np.where((obs[:, 1].astype(int) // 3) % 2 == 0, 1, 5)


# ---------------------------------------------------------------------------- evaluate
def test_evaluate_measures_behaviours() -> None:
    go = evaluate(constant(2), make_corridor, None, 4, seed=0).summary
    assert go["success_rate"] == 1.0 and go["collision_rate"] == 0.0 and go["freezing_rate"] == 0.0
    assert go["time_unit"] == "s" and go["mean_episode_time"] == pytest.approx(
        0.1 * go["mean_length"]
    )
    back = evaluate(constant(3), make_corridor, None, 4, seed=0).summary
    assert back["collision_rate"] == 1.0 and back["freezing_rate"] == 0.0
    osc = evaluate(zigzag, make_corridor, None, 3, seed=0)
    s = osc.summary
    assert s["timeout_rate"] == 1.0 and s["freezing_rate"] == 1.0
    turns = np.where((np.arange(20) // 3) % 2 == 0, -1.0, 1.0)
    assert s["oscillation_rate"] == pytest.approx(oscillation_mask(turns).mean())
    assert s["oscillation_rate"] > 0.9 and s["oscillating_episode_rate"] == 1.0
    # executed angular velocity (rad/s) is used for |Δω| when the env reports it: 6 switches of
    # 2 x 1.5 rad/s over 19 step changes; without it, the table's fractions
    assert s["mean_abs_delta_omega"] == pytest.approx(1.5 * 2 * 6 / 19)
    no_vel = evaluate(zigzag, make_corridor, "no-velocity", 3, seed=0).summary
    assert no_vel["mean_abs_delta_omega"] == pytest.approx(2 * 6 / 19)
    assert len(osc.episodes) == 3 and [e["seed"] for e in osc.episodes] == [0, 1, 2]


def test_evaluate_is_deterministic_and_works_without_an_action_table() -> None:
    def balance(obs):
        return (obs[:, 2] + 0.5 * obs[:, 3] > 0).astype(int)

    a = evaluate(balance, "CartPole-v1", None, 3, seed=4, max_steps=100)
    b = evaluate(
        balance, "CartPole-v1", None, 3, seed=4, max_steps=100, backend="process", n_workers=2
    )
    assert a.to_dict()["episodes"] == b.to_dict()["episodes"]
    assert a.summary["oscillation_rate"] is None and a.summary["success_rate"] is None
    assert a.info["max_steps"] == 100
    assert evaluate(balance, "CartPole-v1", None, 1, seed=4).info["max_steps"] == 500


def test_evaluate_a_tree_policy() -> None:
    from msviper_gym.policy import TreePolicy

    tree = DecisionTree(
        feature=[-1], threshold=[0.0], left=[-1], right=[-1], action=[2], n_features=2
    )
    env = Corridor()
    policy = TreePolicy.from_tree(tree, env)
    s = evaluate(policy, make_corridor, None, 2, seed=0).summary
    assert s["success_rate"] == 1.0
    with pytest.raises(ValueError, match="n_episodes"):
        evaluate(policy, make_corridor, None, 0)


# ---------------------------------------------------------------------------- the old loops
INDOOR = "MSViper/Indoor-v0"
STEPS = 60  # short episodes keep the Indoor comparisons quick


def legacy_evaluate(policy, make_env, scenario, n_episodes, seed, max_steps=None):
    factory = as_env_factory(make_env)
    actor = as_actor(policy)
    probe = factory(scenario, int(seed))
    try:
        horizon = env_horizon(probe)
        angular = angular_fractions(env_attr(probe, "action_table"))
        linear = linear_fractions(env_attr(probe, "action_table"))
    finally:
        probe.close()
    steps = int(max_steps or horizon or 1000)
    with RolloutEngine("inprocess") as engine:
        seeds = [int(seed) + k for k in range(n_episodes)]
        episodes = engine.run(
            actor, factory, scenario, seeds, steps, env_seed=int(seed), record_obs=False
        )
    per_episode = [episode_metrics(ep, angular, linear) for ep in episodes]
    info = {"scenario": scenario, "seed": int(seed), "max_steps": steps, "actor": actor.name}
    return per_episode, summarize(per_episode), info


def legacy_measure_vibration(policy, make_env, scenario, n_episodes, seed, layout, gamma=0.9):
    features = vibration_features(layout)
    seeds = [int(seed) + k for k in range(int(n_episodes))]
    factory = as_env_factory(make_env)
    probe = factory(scenario, int(seed))
    try:
        horizon = env_horizon(probe)
        angular = angular_fractions(env_attr(probe, "action_table"))
        linear = linear_fractions(env_attr(probe, "action_table"))
    finally:
        probe.close()
    with RolloutEngine("inprocess") as engine:
        episodes = engine.run(
            as_actor(policy), factory, scenario, seeds, int(horizon or 1000),
            env_seed=int(seed), record_obs=True,
        )
    summary = summarize([episode_metrics(ep, angular, linear) for ep in episodes])
    per_step = [
        vibration_of_states(np.asarray(ep.obs).reshape(ep.length, -1), features, gamma)
        for ep in episodes
        if ep.length
    ]
    summary["vibration"] = float(np.concatenate(per_step).mean()) if per_step else None
    summary["seeds"] = seeds
    return summary


def legacy_trials(engine, tree, trials, *, factory, eval_scenarios, eval_base, eval_steps,
                  angular, linear=None):
    S = len(eval_scenarios)
    out = {}
    actor = StudentActor(tree)
    for s, scenario in enumerate(eval_scenarios):
        ks = [k for k in trials if k % S == s]
        if not ks:
            continue
        seeds = [eval_base + k // S for k in ks]
        episodes = engine.run(
            actor, factory, scenario, seeds, eval_steps[scenario], env_seed=eval_base,
            record_obs=False,
        )
        for k, ep in zip(ks, episodes, strict=True):
            metrics = episode_metrics(ep, angular, linear)
            metrics["trial"] = k
            metrics["scenario"] = scenario
            out[k] = metrics
    return [out[k] for k in sorted(out)]


def legacy_record(policy, env_id, scenario, seeds, record_obs, steps=None):
    factory = as_env_factory(env_id)
    probe = factory(scenario, int(seeds[0]))
    try:
        steps = int(steps or env_horizon(probe) or 1000)
    finally:
        probe.close()
    with RolloutEngine("inprocess") as engine:
        return engine.run(as_actor(policy), factory, scenario, [int(s) for s in seeds], steps,
                          env_seed=int(seeds[0]), record_obs=record_obs)


def legacy_episode_metrics(episode, angular=None):
    """episode_metrics as the Table I/II and demo reports were made with (its keys and values)."""
    n = episode.length
    success = bool(episode.success) if episode.success is not None else None
    collision = bool(episode.collision) if episode.collision is not None else None
    timeout = episode.timed_out
    out = {
        "seed": episode.seed,
        "length": n,
        "reward": episode.total_reward,
        "reward_per_timestep": episode.total_reward / n if n else 0.0,
        "success": success,
        "collision": collision,
        "timeout": timeout,
        "freezing": bool(timeout and not success and not collision)
        if success is not None
        else None,
        "episode_time": n * episode.dt if episode.dt is not None else float(n),
        "time_unit": "s" if episode.dt is not None else "steps",
        "oscillation": None,
        "oscillating_steps": None,
        "mean_abs_delta_omega": None,
    }
    turns = None
    if angular is not None and n and episode.actions.max() < angular.shape[0]:
        turns = angular[episode.actions]
        mask = oscillation_mask(turns)
        out["oscillating_steps"] = int(mask.sum())
        out["oscillation"] = float(mask.mean())
    omega = episode.omega if episode.omega is not None else turns
    if omega is not None and len(omega) >= 2:
        out["mean_abs_delta_omega"] = float(np.abs(np.diff(omega)).mean())
    return out


def legacy_trajectory(policy, env_id, scenario, seed, max_steps):
    actor = as_actor(policy)
    env = gym.make(env_id, render_mode="rgb_array", render_beams=False, scenario=scenario)
    try:
        limit = int(max_steps or (env.spec.max_episode_steps if env.spec else None) or 1000)
        obs, _ = env.reset(seed=int(seed))
        world = env.unwrapped.world
        poses = [np.asarray(world.robot, dtype=np.float64).copy()]
        peds = [np.asarray(world.ped_pos, dtype=np.float64).copy()]
        goal = np.asarray(world.goal, dtype=np.float64).copy()
        room = (float(world.room[0]), float(world.room[1]))
        rng = actor_rng(int(seed))
        actions, rewards = [], []
        for _ in range(limit):
            action = int(actor.act(np.asarray(obs)[None], [rng])[0])
            obs, reward, terminated, truncated, _ = env.step(action)
            world = env.unwrapped.world
            actions.append(action)
            rewards.append(float(reward))
            poses.append(np.asarray(world.robot, dtype=np.float64).copy())
            peds.append(np.asarray(world.ped_pos, dtype=np.float64).copy())
            if terminated or truncated:
                break
    finally:
        env.close()
    return dict(poses=np.stack(poses), peds=np.stack(peds), goal=goal, room=room,
                actions=np.asarray(actions), rewards=np.asarray(rewards))


# ---------------------------------------------------------------------------- fixtures
@pytest.fixture(scope="module")
def indoor_tree() -> DecisionTree:
    """Heads for the goal in arcs (left of it: turn right, right of it: turn left) and stops
    when the nearest front ring sees something: it reaches goals, collides and freezes."""
    info = probe_env(INDOOR)
    names = info.feature_names
    angle = names.index("goal_angle")
    front = next(i for i, f in enumerate(info.layout) if f.group == "grid" and f.sector == 5)
    return DecisionTree(
        feature=[front, angle, -1, -1, -1],
        threshold=[0.5, 0.0, 0.0, 0.0, 0.0],
        left=[1, 3, -1, -1, -1],
        right=[2, 4, -1, -1, -1],
        action=[3, 3, 3, 0, 4],
        n_features=len(names),
    )


def _synthetic():
    layout = synthetic_layout()

    def make_env(scenario, seed):
        return SyntheticNavEnv(layout)

    return layout, synthetic_tree(layout, seed=1), make_env


# ---------------------------------------------------------------------------- identity
def test_evaluate_equals_the_old_evaluate_on_indoor(indoor_tree) -> None:
    rows, summary, info = legacy_evaluate(indoor_tree, INDOOR, "static", 4, 30, max_steps=STEPS)
    new = evaluate(indoor_tree, INDOOR, "static", 4, 30, max_steps=STEPS)
    assert new.episodes == rows and new.summary == summary and new.info == info
    assert len({(r["length"], r["reward"]) for r in rows}) > 1  # the episodes differ


def test_rows_keep_the_reported_keys_and_values_on_indoor(indoor_tree) -> None:
    """Rows may gain keys, but every key the reports were made with keeps its value."""
    new = evaluate(indoor_tree, INDOOR, "blockade", 3, 50, max_steps=STEPS)
    episodes = legacy_record(indoor_tree, INDOOR, "blockade", [50, 51, 52], False, steps=STEPS)
    angular = angular_fractions(probe_env(INDOOR, "blockade").action_table)
    for row, ep in zip(new.episodes, episodes, strict=True):
        old = legacy_episode_metrics(ep, angular)
        assert {k: row[k] for k in old} == old


def test_evaluate_with_the_env_horizon_equals_the_old_one() -> None:
    _, tree, make_env = _synthetic()
    rows, summary, info = legacy_evaluate(tree, make_env, None, 5, 2)
    new = evaluate(tree, make_env, None, 5, 2)
    assert new.episodes == rows and new.summary == summary and new.info == info


def test_measure_equals_the_old_measure_with_and_without_vibration() -> None:
    layout, tree, make_env = _synthetic()
    old = legacy_measure_vibration(tree, make_env, None, 3, 5, layout)
    assert measure(tree, make_env, n_episodes=3, seed=5, layout=layout) == old
    plain = measure(tree, make_env, n_episodes=3, seed=5)
    _, summary, _ = legacy_evaluate(tree, make_env, None, 3, 5)
    assert plain == {**summary, "vibration": None, "seeds": [5, 6, 7]}
    result = measure_episodes(tree, make_env, n_episodes=3, seed=5, layout=layout)
    assert result.summary == old and all("vibration" in row for row in result.episodes)


def test_round_robin_trials_equal_the_distillers_on_indoor(indoor_tree) -> None:
    """Two scenarios dealt round robin, a first round and a halving round, one shared engine."""
    factory = as_env_factory(INDOOR)
    scenarios = ["static", "pedestrians"]
    info = probe_env(factory, scenarios)
    ctx = dict(factory=factory, eval_scenarios=scenarios, eval_base=2**31 + 7,
               eval_steps={"static": STEPS, "pedestrians": STEPS - 20},
               angular=angular_fractions(info.action_table),
               linear=linear_fractions(info.action_table))
    with RolloutEngine("inprocess") as engine:
        for trials in (range(0, 3), range(3, 6)):
            old = legacy_trials(engine, indoor_tree, trials, **ctx)
            new = evaluate_trials(
                StudentActor(indoor_tree), factory,
                round_robin(scenarios, ctx["eval_base"], trials),
                max_steps=ctx["eval_steps"], env_info=info, engine=engine,
                env_seed=ctx["eval_base"],
            )
            assert new.labelled_rows() == old
            assert summarize(new.labelled_rows()) == summarize(old)


def test_recordings_equal_the_old_table2_record_on_indoor(indoor_tree) -> None:
    seeds = [11, 12, 13]
    old = legacy_record(indoor_tree, INDOOR, "blockade", seeds, True, steps=STEPS)
    new = evaluate(indoor_tree, INDOOR, "blockade", seeds=seeds, max_steps=STEPS,
                   record=("obs",))
    assert len(new.recordings) == len(old)
    for a, b in zip(old, new.recordings, strict=True):
        assert (a.seed, a.index, a.length) == (b.seed, b.index, b.length)
        np.testing.assert_array_equal(a.actions, b.actions)
        np.testing.assert_array_equal(a.rewards, b.rewards)
        np.testing.assert_array_equal(a.obs, b.obs)
        np.testing.assert_array_equal(a.omega, b.omega)
        assert (a.success, a.collision, a.timeout, a.timed_out, a.terminated, a.truncated) == (
            b.success, b.collision, b.timeout, b.timed_out, b.terminated, b.truncated
        )
    assert new.recording(12).seed == 12


def test_positions_equal_the_old_trajectory_pass_on_indoor(indoor_tree) -> None:
    old = legacy_trajectory(indoor_tree, INDOOR, "pedestrians", 40, STEPS)
    new = evaluate(indoor_tree, INDOOR, "pedestrians", seeds=[40, 41], max_steps=STEPS,
                   record=("positions", "velocity"))
    ep = new.recording(40)
    np.testing.assert_array_equal(ep.actions, old["actions"])
    np.testing.assert_array_equal(ep.rewards, old["rewards"])
    np.testing.assert_array_equal(ep.extra["positions"], old["poses"])
    np.testing.assert_array_equal(ep.extra["ped_positions"], old["peds"])
    np.testing.assert_array_equal(ep.extra["goal"], old["goal"])
    assert ep.extra["room"] == old["room"]
    assert ep.extra["velocity"].shape == (ep.length, 2)
    np.testing.assert_array_equal(ep.extra["velocity"][:, 1], ep.omega)
    # recording positions steps one env at a time; the rows are those of the batched run
    assert new.episodes == evaluate(indoor_tree, INDOOR, "pedestrians", seeds=[40, 41],
                                    max_steps=STEPS).episodes


# ---------------------------------------------------------------------------- the runner
def test_trials_in_any_order_and_seed_gaps_give_the_rows_of_single_runs() -> None:
    _, tree, make_env = _synthetic()
    trials = [Trial(0, "a", 9), Trial(1, "b", 3), Trial(2, "a", 4), Trial(3, "a", 5)]
    res = evaluate_trials(tree, make_env, trials)
    assert [r["seed"] for r in res.episodes] == [9, 3, 4, 5]
    assert [ep.index for ep in res.recordings] == [0, 1, 2, 3]
    for row, t in zip(res.episodes, trials, strict=True):
        assert evaluate(tree, make_env, t.scenario, seeds=[t.seed]).episodes == [row]
    assert res.info["scenarios"] == ["a", "b"] and res.info["env_seed"] == 9
    assert set(res.by_scenario()) == {"a", "b"}
    assert res.by_scenario()["b"] == summarize([res.episodes[1]])
    assert [r["seed"] for r in res.rows("a")] == [9, 4, 5]


def test_round_robin_deals_scenarios_and_seeds() -> None:
    assert round_robin(["x", "y"], 100, range(5)) == [
        Trial(0, "x", 100), Trial(1, "y", 100), Trial(2, "x", 101), Trial(3, "y", 101),
        Trial(4, "x", 102),
    ]
    assert trials_of(None, [7, 3]) == [Trial(0, None, 7), Trial(1, None, 3)]
    with pytest.raises(EvaluationError, match="at least one scenario"):
        round_robin([], 0, range(2))


def test_rows_pick_an_episode_without_running_again() -> None:
    _, tree, make_env = _synthetic()
    res = evaluate(tree, make_env, None, 6, 0)
    frozen = res.rows(freezing=True)
    assert res.first("freezing") == (frozen[0]["seed"] if frozen else None)
    assert res.first("no-such-flag", default=-1) == -1
    with pytest.raises(EvaluationError, match="no episode with seed 99"):
        res.recording(99)


def test_the_process_backend_gives_the_same_rows_and_recordings() -> None:
    _, tree, make_env = _synthetic()
    a = evaluate(tree, make_env, None, 3, 1, record=("obs", "velocity"), info_keys=("timeout",))
    b = evaluate(tree, make_env, None, 3, 1, record=("obs", "velocity"), info_keys=("timeout",),
                 backend="process", n_workers=2)
    assert a.episodes == b.episodes
    for x, y in zip(a.recordings, b.recordings, strict=True):
        np.testing.assert_array_equal(x.obs, y.obs)
        assert x.extra["info"] == y.extra["info"] and len(x.extra["info"]["timeout"]) == x.length


def test_bad_requests_are_named() -> None:
    _, tree, make_env = _synthetic()
    with pytest.raises(EvaluationError, match=r"unknown recording 'positon'.*'positions'\?"):
        evaluate(tree, make_env, None, 1, record=("positon",))
    with pytest.raises(EvaluationError, match="no trials"):
        evaluate_trials(tree, make_env, [])
    with pytest.raises(EvaluationError, match="disagrees"):
        evaluate(tree, make_env, None, 3, seeds=[1, 2])
    with pytest.raises(ValueError, match="n_episodes"):
        evaluate(tree, make_env, None, 0)
    with pytest.raises(EvaluationError, match="no step cap for scenario 'b'; it has \\['a'\\]"):
        evaluate_trials(tree, make_env, trials_of("b", [1]), max_steps={"a": 5})
    info = probe_env(make_env, "a")  # a given cap needs no horizon of an unprobed scenario
    assert evaluate_trials(tree, make_env, trials_of("b", [1]), max_steps=4,
                           env_info=info).episodes[0]["length"] <= 4


# ---------------------------------------------------------------------------- per-episode info
class TurningCorridor(Corridor):
    """The corridor, declaring a per-episode info entry: the share of its steps spent turning
    (reported from the second step on, so the row takes the last value that was reported)."""

    metadata: ClassVar[dict] = {"render_modes": [], "episode_info_keys": ("turn_share",)}

    def reset(self, *, seed=None, options=None):
        self.turns = 0
        return super().reset(seed=seed, options=options)

    def step(self, action):
        self.turns += STANDARD_ACTIONS.fractions[int(action)][1] != 0
        obs, reward, terminated, truncated, info = super().step(action)
        if self.t >= 2:
            info["turn_share"] = self.turns / self.t
        return obs, reward, terminated, truncated, info


def make_turning(scenario, seed):
    return TurningCorridor()


def test_declared_episode_info_is_kept_per_episode_and_averaged() -> None:
    from msviper_gym.evaluation import declared_episode_info

    assert declared_episode_info(make_turning) == ("turn_share",)
    assert declared_episode_info(make_corridor) == ()
    assert probe_env(make_turning).episode_info_keys == ("turn_share",)
    # zigzag turns every step (share 1), a right turn then forward ... (policy by time)
    res = evaluate(zigzag, make_turning, None, 3, seed=0)
    assert [row["turn_share"] for row in res.episodes] == [1.0, 1.0, 1.0]
    assert res.summary["mean_turn_share"] == 1.0 and res.info["episode_info"] == ["turn_share"]
    assert len(res.recordings[0].extra["info"]["turn_share"]) == res.recordings[0].length

    def turn_twice(obs):
        return np.where(obs[:, 1] < 2, 1, 2)  # turn at t = 0, 1, then forward

    mixed = evaluate(turn_twice, make_turning, None, 2, seed=0)
    for row in mixed.episodes:  # forward at 0.25/step reaches 10 in well under 20 steps
        assert row["turn_share"] == pytest.approx(2 / row["length"])
    assert mixed.summary["mean_turn_share"] == pytest.approx(
        np.mean([2 / row["length"] for row in mixed.episodes])
    )
    assert mixed.by_scenario()[None]["mean_turn_share"] == mixed.summary["mean_turn_share"]
    # an env that declares nothing: rows and summary as before; asked explicitly: None
    plain = evaluate(zigzag, make_corridor, None, 2, seed=0)
    assert "turn_share" not in plain.episodes[0] and "mean_turn_share" not in plain.summary
    asked = evaluate(zigzag, make_corridor, None, 2, seed=0, episode_info=("turn_share",))
    assert asked.episodes[0]["turn_share"] is None and asked.summary["mean_turn_share"] is None
    assert {k: v for k, v in asked.episodes[0].items() if k != "turn_share"} == plain.episodes[0]
    one_step = evaluate(constant(3), make_turning, None, 1, seed=0, max_steps=1)
    assert one_step.episodes[0]["turn_share"] is None  # never reported


def test_findfollow_rows_carry_the_following_share() -> None:
    def make_ff(scenario, seed):
        return gym.make("MSViper/FindFollow-v0", scenario=scenario)

    res = evaluate(constant(0), make_ff, "follow", 2, seed=3, max_steps=40)
    for row, ep in zip(res.episodes, res.recordings, strict=True):
        env = make_ff("follow", 0)
        env.reset(seed=row["seed"])
        for action in ep.actions:
            *_, info = env.step(int(action))
        assert row["following_share"] == info["following_share"]
        assert 0.0 <= row["following_share"] <= 1.0
    assert res.summary["mean_following_share"] == pytest.approx(
        np.mean([row["following_share"] for row in res.episodes])
    )
