"""``msviper_gym.testing``: the plugin authors' checks under the path they import them from."""

from __future__ import annotations

from msviper_gym import testing
from msviper_gym.fixes import testing as fixes_testing


def test_every_name_is_the_fixes_testing_one() -> None:
    for name in testing.__all__:
        assert getattr(testing, name) is getattr(fixes_testing, name), name
    assert set(fixes_testing.__all__) <= set(testing.__all__)
    assert "re-export" in (testing.__doc__ or "")


def test_the_checks_run_from_the_old_path() -> None:
    findings = testing.check_detector(_stop_detector())
    assert findings.nodes
    change = testing.check_modifier(_stop_modifier(), detector=_stop_detector())
    assert change.n_plus > 0


def _stop_detector():
    from msviper_gym.plugins import Finding, Findings

    class Stops:
        name = "stops"
        description = "flags the stop leaves"

        def detect(self, context):
            tree = context.tree
            return Findings(self.name, [Finding(int(i)) for i in
                                        (tree.is_leaf & (tree.action == 3)).nonzero()[0]])

    return Stops()


def _stop_modifier():
    class Go:
        name = "go"
        description = "drives the flagged leaves forward"

        def modify(self, tree, findings, context):
            for n in findings.nodes:
                tree.set_leaf_action(n, 2)

    return Go()
