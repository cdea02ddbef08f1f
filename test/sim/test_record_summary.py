"""The recorder's closing summary and exit status (``pam_sim.graph.record_command.summarize``), without ROS."""
import pytest

from pam_sim.bags.writer import BagWriter
from pam_sim.graph.record_command import summarize

STRING = "std_msgs/msg/String"


@pytest.mark.parametrize("best_effort, code", [(False, 1), (True, 0)])
def test_lost_messages_fail_the_recording_only_on_a_reliable_topic(tmp_path, capsys, best_effort, code):
    bag = BagWriter(tmp_path / "bag", "mcap")
    states, clock = bag.add_topic("/joint_states", STRING, []), bag.add_topic("/clock", STRING, [])
    clock.best_effort = True
    lossy = clock if best_effort else states
    lossy.lost = 38
    bag.close()
    assert summarize(bag, "SIGINT") == code
    err = capsys.readouterr().err
    assert f"{lossy.name}: 0 (38 lost)" in err
    if best_effort:
        assert "record: best-effort messages published but never received: /clock: 38 (allowed by their QoS)" in err
        assert "error" not in err
    else:
        assert "pam-arm record: error: messages published but never received: /joint_states: 38;" in err
