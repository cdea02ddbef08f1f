"""``pam-arm record``'s topic selection (-a, -e, -x), as ``ros2 bag record`` selects."""
from pam_sim.graph.record_selection import TopicSelection


def test_all_regex_and_exclude():
    assert not TopicSelection().wants("/a")
    assert TopicSelection(all=True).wants("/a")
    assert TopicSelection(regex="^/arm/").wants("/arm/x") and not TopicSelection(regex="^/arm/").wants("/x/arm/")
    picky = TopicSelection(all=True, exclude="^/rosout$|_debug$")
    assert picky.wants("/a") and not picky.wants("/rosout") and not picky.wants("/q_debug")
    assert not picky.keeps("/rosout") and TopicSelection().keeps("/rosout")
