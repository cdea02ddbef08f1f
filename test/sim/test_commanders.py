"""The one-commander rule as plain state (the nodes' graph polls: test_node_faults)."""
import pytest

from pam_sim.nodes.commanders import Commanders


@pytest.mark.parametrize("refuse", [True, False])
def test_a_second_commander_is_a_conflict_and_refused_only_where_asked(refuse):
    rule = Commanders(refuse)
    assert not rule.update(1, 0) and rule.conflict() == "" and not rule.refusing
    assert rule.update(2, 0)  # changed
    assert rule.refusing is refuse and rule.need_fresh is refuse
    assert rule.conflict() == "2 publishers on pressure_commands" + (
        " (commands refused, safe state applied)" if refuse else "")
    assert not rule.update(2, 0)  # the same conflict again: no change to log
    assert rule.update(1, 0) and rule.conflict() == "" and not rule.refusing
    assert rule.need_fresh is refuse  # kept until the node accepts a fresh command


def test_another_pressure_writer_is_a_conflict_that_refuses_nothing():
    rule = Commanders(True)
    assert rule.update(1, 1)
    assert rule.conflict() == "1 other publisher(s) on muscle_pressures" and not rule.refusing
    assert rule.update(3, 1)
    assert rule.conflict() == ("3 publishers on pressure_commands (commands refused, safe state applied); "
                               "1 other publisher(s) on muscle_pressures")
