"""The bounds docs/recording.md and docs/nodes.md print are the code's constants."""
import pytest

from doc_figures import after
from pam_sim.bags import writer
from pam_sim.graph import record


def test_the_drain_bound():
    (limit,) = after("docs/recording.md", "for\n  at most `DRAIN_LIMIT_S` =", 1)
    assert limit.value == record.DRAIN_LIMIT_S


def test_the_checkpoint_interval():
    (interval,) = after("docs/recording.md", "**checkpoints at most every `CHECKPOINT_S` =", 1)
    assert interval.value == writer.CHECKPOINT_S


def test_the_take_period():
    (period,) = after("docs/recording.md", "every `TAKE_PERIOD_S` =", 1)
    assert period.value * 1e-3 == record.TAKE_PERIOD_S  # printed in ms


@pytest.mark.parametrize("doc", ["docs/recording.md", "docs/nodes.md"])
def test_the_teardown_bound(doc):
    from pam_interfaces.runtime.stop_signal import TEARDOWN_LIMIT_S

    (limit,) = after(doc, "gets at most `TEARDOWN_LIMIT_S` =", 1)
    assert limit.value == TEARDOWN_LIMIT_S
