"""Publishers of the control topics keep a deep history; subscribers stay newest-only; both match."""
import pytest

from pam_interfaces import qos, topics


@pytest.mark.parametrize("name", [topics.JOINT_STATES, topics.PRESSURE_COMMANDS, topics.MUSCLE_PRESSURES])
def test_control_publishers_keep_history_and_match_the_newest_only_readers(name):
    pub, sub = qos.publisher_qos(name), qos.qos_for(name)
    assert sub is qos.CONTROL_QOS and sub.depth == 1
    assert pub.depth == qos.CONTROL_PUBLISHER_DEPTH >= 5000  # 5 s of samples at the paper's 1 kHz
    assert (pub.reliability, pub.durability, pub.history) == (sub.reliability, sub.durability, sub.history)
    assert qos.compatible(pub.to_rclpy(), sub.to_rclpy())


@pytest.mark.parametrize("name", [topics.DESIRED_TRAJECTORY, topics.DIAGNOSTICS, topics.CLOCK])
def test_other_topics_publish_with_their_contract_profile(name):
    assert qos.publisher_qos(name) is qos.qos_for(name)


def test_unknown_topics_are_refused():
    with pytest.raises(KeyError):
        qos.publisher_qos("not_a_topic")
