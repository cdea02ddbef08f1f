"""QoS profiles of the contract, and their rosbag2 description.

The profiles are held as plain :class:`QosSpec` values so that this module imports
without rclpy; :meth:`QosSpec.to_rclpy` builds the ``rclpy.qos.QoSProfile`` (lazy
import). Subscribers of a topic use the profile returned by :func:`qos_for`,
publishers the one of :func:`publisher_qos` (the same policies, a deeper history for
the control topics), so that they are always compatible.

Choices (also in ``docs/interfaces.md``)
----------------------------------------
``joint_states``, ``pressure_commands``, ``muscle_pressures`` — :data:`CONTROL_QOS`
    RELIABLE, KEEP_LAST depth 1, VOLATILE for subscribers; publishers use the same
    profile with depth :data:`CONTROL_PUBLISHER_DEPTH` (:func:`publisher_qos`).

    * RELIABLE because in lockstep mode the simulator publishes a state and then
      waits for the matching command: one lost sample would stall the loop (or
      silently skip a step). On loopback, reliability costs nothing measurable.
    * subscriber depth 1 because these are "latest value" signals: in realtime mode
      a node that falls behind must act on the newest state/command, never work
      through a backlog of stale ones.
    * publisher depth :data:`CONTROL_PUBLISHER_DEPTH` (5000 samples: 5 s at the
      paper's 1 kHz, 0.5 s at the schema's highest ``control_rate_hz``, 10 kHz) because a
      reliable KEEP_LAST writer drops a sample from its history once ``depth`` newer ones
      are published, whether or
      not every reader has it. With depth 1 a slower third-party reader (a recorder
      on a busy machine) silently lost samples even in lockstep, where the
      simulator publishes the next state as soon as the controller answered. Depth
      only sizes the writer's history: history and depth play no part in QoS
      matching, and a depth-1 reader still sees only the newest sample.
    * VOLATILE because a state or command from before a node started is stale and
      must not be replayed to it (a late-joining valve driver must never apply an
      old command).

``desired_trajectory`` — :data:`TRAJECTORY_QOS`
    RELIABLE, KEEP_LAST depth 10, TRANSIENT_LOCAL.

    A trajectory message is a plan, not a sample: it may be published once for a
    whole experiment, or streamed in segments. TRANSIENT_LOCAL lets a controller
    that starts after the trajectory node still receive the latest plan; depth 10
    keeps a short burst of streamed segments from being overwritten before the
    controller reads them. (A TRANSIENT_LOCAL publisher also serves VOLATILE
    subscribers such as ``ros2 topic echo``.)

``/diagnostics`` — :data:`DIAGNOSTICS_QOS`
    The ROS default (RELIABLE, KEEP_LAST 10, VOLATILE), which is what
    ``diagnostic_aggregator``, ``rqt_robot_monitor`` and ``ros2 topic echo`` expect.

``/clock`` — :data:`CLOCK_QOS`
    KEEP_LAST depth 1, BEST_EFFORT, VOLATILE: the ROS convention
    (``rclcpp::ClockQoS``, and what rclpy's ``TimeSource`` subscribes with). A
    stale clock sample is useless; the newest one supersedes it. The lockstep
    loop never depends on ``/clock`` delivery: every ``joint_states`` message
    carries its own stamp.
"""

from __future__ import annotations

from dataclasses import dataclass, replace
from enum import StrEnum
from typing import TYPE_CHECKING, Any, Final, Sequence

from pam_interfaces import topics

if TYPE_CHECKING:  # pragma: no cover - typing only
    from rclpy.qos import QoSProfile

__all__ = [
    "CLOCK_QOS",
    "CONTROL_PUBLISHER_DEPTH",
    "CONTROL_QOS",
    "DIAGNOSTICS_QOS",
    "TRAJECTORY_QOS",
    "Durability",
    "History",
    "QosSpec",
    "Reliability",
    "compatible",
    "describe_offers",
    "describe_qos",
    "offered_qos_profiles",
    "publisher_qos",
    "qos_for",
]


class History(StrEnum):
    """History policy, valued by its rmw/rosbag2 (metadata v9) string."""

    KEEP_LAST = "keep_last"
    KEEP_ALL = "keep_all"


class Reliability(StrEnum):
    """Reliability policy, valued by its rmw/rosbag2 (metadata v9) string."""

    RELIABLE = "reliable"
    BEST_EFFORT = "best_effort"


class Durability(StrEnum):
    """Durability policy, valued by its rmw/rosbag2 (metadata v9) string."""

    VOLATILE = "volatile"
    TRANSIENT_LOCAL = "transient_local"


@dataclass(frozen=True)
class QosSpec:
    """A QoS profile as plain data (only the policies this project sets).

    Deadline and lifespan are left unspecified (infinite) and liveliness at the
    system default, as in every stock ROS profile: setting liveliness explicitly
    would make rmw report a compatibility *warning* against every default peer
    (rclpy's TimeSource, ``ros2 topic echo``, rosbag2).

    Attributes
    ----------
    reliability : Reliability
    durability : Durability
    history : History
    depth : int
        Queue depth for KEEP_LAST (>= 1); ignored for KEEP_ALL.
    """

    reliability: Reliability
    durability: Durability
    history: History = History.KEEP_LAST
    depth: int = 1

    def __post_init__(self) -> None:
        """Validate the depth."""
        if self.history is History.KEEP_LAST and self.depth < 1:
            raise ValueError(f"KEEP_LAST QoS needs depth >= 1, got {self.depth}")

    def to_rclpy(self) -> QoSProfile:
        """Build the equivalent ``rclpy.qos.QoSProfile`` (imports rclpy lazily).

        Returns
        -------
        rclpy.qos.QoSProfile
        """
        from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy

        # each policy member is named as its rclpy counterpart (KEEP_LAST, BEST_EFFORT, TRANSIENT_LOCAL, ...)
        return QoSProfile(history=HistoryPolicy[self.history.name], depth=self.depth,
                          reliability=ReliabilityPolicy[self.reliability.name],
                          durability=DurabilityPolicy[self.durability.name])


CONTROL_QOS: Final[QosSpec] = QosSpec(
    Reliability.RELIABLE, Durability.VOLATILE, History.KEEP_LAST, 1
)
"""``joint_states``, ``pressure_commands``, ``muscle_pressures``: reliable, depth 1, volatile."""

TRAJECTORY_QOS: Final[QosSpec] = QosSpec(
    Reliability.RELIABLE, Durability.TRANSIENT_LOCAL, History.KEEP_LAST, 10
)
"""``desired_trajectory``: reliable, depth 10, transient-local (late joiners get the plan)."""

COMMAND_QOS: Final[QosSpec] = QosSpec(
    Reliability.RELIABLE, Durability.VOLATILE, History.KEEP_LAST, 10
)
"""``joint_trajectory``: the system default profile, as joint_trajectory_controller subscribes."""

DESCRIPTION_QOS: Final[QosSpec] = QosSpec(
    Reliability.RELIABLE, Durability.TRANSIENT_LOCAL, History.KEEP_LAST, 1
)
"""``robot_description``: reliable, depth 1, transient-local (robot_state_publisher's profile)."""

DIAGNOSTICS_QOS: Final[QosSpec] = QosSpec(
    Reliability.RELIABLE, Durability.VOLATILE, History.KEEP_LAST, 10
)
"""``/diagnostics``: the ROS default profile."""

CLOCK_QOS: Final[QosSpec] = QosSpec(
    Reliability.BEST_EFFORT, Durability.VOLATILE, History.KEEP_LAST, 1
)
"""``/clock``: best effort, depth 1, volatile (``rclcpp::ClockQoS`` / rclpy TimeSource)."""

_BY_TOPIC: Final[dict[str, QosSpec]] = {
    topics.JOINT_STATES: CONTROL_QOS,
    topics.PRESSURE_COMMANDS: CONTROL_QOS,
    topics.MUSCLE_PRESSURES: CONTROL_QOS,
    topics.DESIRED_TRAJECTORY: TRAJECTORY_QOS,
    topics.DIAGNOSTICS: DIAGNOSTICS_QOS,
    topics.CLOCK: CLOCK_QOS,
    topics.JOINT_TRAJECTORY: COMMAND_QOS,
    topics.ROBOT_DESCRIPTION: DESCRIPTION_QOS,
}


def qos_for(topic: str) -> QosSpec:
    """Return the profile of a contract topic.

    Parameters
    ----------
    topic : str
        A default topic name from :mod:`pam_interfaces.topics`. A namespaced or
        remapped form is accepted: only the last path component is matched for
        the relative topics (``/arm_a/joint_states`` → ``joint_states``);
        ``clock`` and ``diagnostics`` are matched with or without the leading ``/``.

    Returns
    -------
    QosSpec

    Raises
    ------
    KeyError
        If the topic is not part of the contract.
    """
    if topic in _BY_TOPIC:
        return _BY_TOPIC[topic]
    base = topic.rstrip("/").rsplit("/", 1)[-1]
    for candidate in (base, "/" + base):
        if candidate in _BY_TOPIC:
            return _BY_TOPIC[candidate]
    raise KeyError(f"{topic!r} is not a pam_interfaces topic; known: {sorted(_BY_TOPIC)}")


CONTROL_PUBLISHER_DEPTH: Final[int] = 5000
"""History depth of the control topics' publishers (see the module docstring): 5 s of samples at 1 kHz.
A reader that falls further behind than this loses the oldest samples. The margin is for starved
readers: a listener in ``test_record_load`` fell 1,100 states behind a lockstep run beside a CPU hog.
Measured here at depth 1,000 and 5,000 alike: a publisher adds 2.9 MB of RSS, 8,000 published
``JointState`` messages 0.09 MB more, and a publish takes 17-23 us. A reader silent for longer than
the discovery lease (``runtime.discovery.LEASE_S``) is dropped whatever the depth."""


def publisher_qos(topic: str) -> QosSpec:
    """Return the profile a publisher of ``topic`` uses.

    :func:`qos_for`, with history depth :data:`CONTROL_PUBLISHER_DEPTH` for the
    control topics (:data:`CONTROL_QOS`).

    Raises
    ------
    KeyError
        If the topic is not part of the contract.
    """
    spec = qos_for(topic)
    return replace(spec, depth=CONTROL_PUBLISHER_DEPTH) if spec is CONTROL_QOS else spec


def _duration_dict(value: Any) -> dict[str, int]:
    """Convert an rclpy Duration (or None) to rosbag2's ``{sec, nsec}`` mapping."""
    if value is None:
        return {"sec": 0, "nsec": 0}
    ns = int(value.nanoseconds)
    return {"sec": ns // 1_000_000_000, "nsec": ns % 1_000_000_000}


def describe_qos(profile: QosSpec | Any) -> dict[str, Any]:
    """Describe a QoS profile as one rosbag2 ``offered_qos_profiles`` entry.

    The mapping follows the rosbag2 metadata format version 9 (ROS 2 Jazzy), where
    policies are written by name rather than by enum number and durations as
    ``{sec, nsec}``::

        history: keep_last
        depth: 1
        reliability: reliable
        durability: volatile
        deadline: {sec: 0, nsec: 0}
        lifespan: {sec: 0, nsec: 0}
        liveliness: system_default
        liveliness_lease_duration: {sec: 0, nsec: 0}
        avoid_ros_namespace_conventions: false

    A zero duration means "unspecified" (the rmw default, i.e. infinite). A bag
    recorded from a live graph by ``ros2 bag record`` shows the profiles as the
    rmw resolved them (e.g. ``liveliness: automatic`` and the infinite-duration
    sentinel); both forms are read back by rosbag2 and by ``rosbags``.

    Parameters
    ----------
    profile : QosSpec or rclpy.qos.QoSProfile
        A profile of this module, or any rclpy profile (read through its
        ``history``, ``depth``, ``reliability``, ``durability``, ``deadline``,
        ``lifespan``, ``liveliness``, ``liveliness_lease_duration`` and
        ``avoid_ros_namespace_conventions`` attributes; rclpy enum names are
        lower-cased, so e.g. ``SYSTEM_DEFAULT`` becomes ``system_default``).

    Returns
    -------
    dict
        Plain ``str``/``int``/``bool``/``dict`` values, ready for ``yaml.safe_dump``.
    """
    if isinstance(profile, QosSpec):
        return {
            "history": profile.history.value,
            "depth": int(profile.depth),
            "reliability": profile.reliability.value,
            "durability": profile.durability.value,
            "deadline": _duration_dict(None),
            "lifespan": _duration_dict(None),
            "liveliness": "system_default",
            "liveliness_lease_duration": _duration_dict(None),
            "avoid_ros_namespace_conventions": False,
        }
    return {
        "history": profile.history.name.lower(),
        "depth": int(profile.depth),
        "reliability": profile.reliability.name.lower(),
        "durability": profile.durability.name.lower(),
        "deadline": _duration_dict(profile.deadline),
        "lifespan": _duration_dict(profile.lifespan),
        "liveliness": profile.liveliness.name.lower(),
        "liveliness_lease_duration": _duration_dict(profile.liveliness_lease_duration),
        "avoid_ros_namespace_conventions": bool(profile.avoid_ros_namespace_conventions),
    }


def offered_qos_profiles(topic: str) -> list[dict[str, Any]]:
    """Return the ``offered_qos_profiles`` list a recorder should store for a topic.

    Parameters
    ----------
    topic : str
        A contract topic (see :func:`qos_for`).

    Returns
    -------
    list of dict
        One entry (this project has one publisher profile per topic). In a Jazzy
        ``metadata.yaml`` this list is written as YAML under
        ``topics_with_message_count[*].topic_metadata.offered_qos_profiles``; the
        sqlite3/mcap storage plugins keep the same list serialised as a YAML string.
    """
    return [describe_qos(qos_for(topic))]


def compatible(offer: QoSProfile, reader: QoSProfile) -> bool:
    """Whether a publisher offering ``offer`` can serve a reader asking for ``reader``."""
    from rclpy.qos import DurabilityPolicy, ReliabilityPolicy

    reliable_ok = reader.reliability != ReliabilityPolicy.RELIABLE or offer.reliability == ReliabilityPolicy.RELIABLE
    latched_ok = (reader.durability != DurabilityPolicy.TRANSIENT_LOCAL
                  or offer.durability == DurabilityPolicy.TRANSIENT_LOCAL)
    return reliable_ok and latched_ok


def describe_offers(topic: str, offers: Sequence[QoSProfile]) -> list[dict[str, Any]]:
    """rosbag2 ``offered_qos_profiles`` entries of ``offers``.

    The graph reports history ``unknown`` (depth 0) for remote publishers; for a topic of the
    suite's contract whose reliability and durability match the contract profile, history and
    depth are taken from the contract, so that a replay can recreate the publisher faithfully.
    """
    key = topics.suite_topic(topic)
    contract = None if key is None else describe_qos(qos_for(key))
    entries = []
    for profile in offers:
        entry = describe_qos(profile)
        if (
            contract is not None
            and entry["history"] == "unknown"
            and all(entry[k] == contract[k] for k in ("reliability", "durability"))
        ):
            entry.update(history=contract["history"], depth=contract["depth"])
        entries.append(entry)
    return entries
