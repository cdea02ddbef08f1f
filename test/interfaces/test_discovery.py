"""The participant profile every pam_arm process names before ``rclpy.init``."""
import os
import subprocess
import sys
import xml.etree.ElementTree as ElementTree

import pytest

from pam_interfaces.runtime import discovery
from pam_interfaces.runtime.discovery import (
    LEASE_S,
    PROFILE,
    PROFILE_VARIABLES,
    RESERVE_S,
    claim_participant_id,
    loopback_only,
    participant_profile,
    release_participant_id,
    tool_profile,
    use_discovery_profile,
)

NS = {"f": "http://www.eprosima.com/XMLSchemas/fastRTPS_Profiles"}


def test_the_profile_is_a_default_participant_profile_with_more_initial_announcements():
    root = ElementTree.parse(PROFILE).getroot()
    participant = root.find("f:participant", NS)
    assert participant.get("is_default_profile") == "true"
    announcements = participant.find("f:rtps/f:builtin/f:discovery_config/f:initialAnnouncements", NS)
    count = int(announcements.find("f:count", NS).text)
    period = announcements.find("f:period", NS)
    period_s = int(period.find("f:sec", NS).text) + int(period.find("f:nanosec", NS).text) * 1e-9
    assert count * period_s >= 3.0  # covers Fast DDS's 3 s periodic announcement


def user_data_addresses(path):
    """Return the UDPv4 addresses of a profile's default user-data locators ([] when it names none)."""
    rtps = ElementTree.parse(path).getroot().find("f:participant/f:rtps", NS)
    return [a.text for a in rtps.findall("f:defaultUnicastLocatorList/f:locator/f:udpv4/f:address", NS)]


def test_the_profile_puts_user_data_on_udp_loopback_only():
    """No shared-memory port of a participant's own, which a SIGKILL leaves the others waiting on."""
    rtps = ElementTree.parse(PROFILE).getroot().find("f:participant/f:rtps", NS)
    locators = rtps.findall("f:defaultUnicastLocatorList/f:locator", NS)
    assert [[child.tag.split("}")[1] for child in locator] for locator in locators] == [["udpv4"]]
    assert user_data_addresses(PROFILE) == ["127.0.0.1"]


@pytest.mark.parametrize(("environ", "expected"), [
    ({"ROS_AUTOMATIC_DISCOVERY_RANGE": "LOCALHOST"}, True),
    ({"ROS_AUTOMATIC_DISCOVERY_RANGE": "OFF"}, True),
    ({"ROS_AUTOMATIC_DISCOVERY_RANGE": "SUBNET"}, False),
    ({"ROS_AUTOMATIC_DISCOVERY_RANGE": "SYSTEM_DEFAULT"}, False),
    ({}, False),  # rmw's default range is the subnet
    ({"ROS_AUTOMATIC_DISCOVERY_RANGE": "LOCALHOST", "ROS_STATIC_PEERS": "192.168.0.7"}, False),
])
def test_loopback_only_means_discovery_stays_on_this_host(environ, expected):
    assert loopback_only(environ) is expected


def duration_s(element):
    return int(element.find("f:sec", NS).text) + int(element.find("f:nanosec", NS).text) * 1e-9


def test_participants_announce_and_writers_heartbeat_well_within_a_restart_budget():
    root = ElementTree.parse(PROFILE).getroot()
    announcement = root.find("f:participant/f:rtps/f:builtin/f:discovery_config/f:leaseAnnouncement", NS)
    writer = root.find("f:data_writer", NS)
    assert writer.get("is_default_profile") == "true"
    heartbeat = writer.find("f:times/f:heartbeatPeriod", NS)
    assert duration_s(announcement) <= 0.5 and duration_s(heartbeat) <= 0.1  # a restart rejoins within 2 s


def test_the_profile_announces_a_lease_the_reservation_outlasts():
    root = ElementTree.parse(PROFILE).getroot()
    lease = root.find("f:participant/f:rtps/f:builtin/f:discovery_config/f:leaseDuration", NS)
    assert duration_s(lease) == LEASE_S < RESERVE_S


def dead_pid():
    """Return the pid of a process that has ended (and been reaped)."""
    proc = subprocess.Popen([sys.executable, "-c", "pass"])
    proc.wait()
    return proc.pid


@pytest.fixture
def registry(tmp_path, monkeypatch):
    monkeypatch.setattr(discovery, "registry_dir", lambda: tmp_path)
    monkeypatch.setattr(discovery, "_claimed", {})
    monkeypatch.setattr(discovery, "_unclaimed", set())
    monkeypatch.setattr(discovery.atexit, "register", lambda *args: None)  # no release into the real registry
    monkeypatch.setattr(discovery, "_port_free", lambda domain, k: True)
    return tmp_path


def test_live_processes_get_distinct_ids_and_a_released_one_is_handed_out_again(registry):
    ids = [claim_participant_id(7, pid=os.getpid() if k == 0 else os.getppid(), directory=registry) for k in range(2)]
    assert ids == [0, 1]
    release_participant_id(7, 0, pid=os.getpid(), directory=registry)
    assert claim_participant_id(7, pid=os.getpid(), now=0.0, directory=registry) == 0


def test_a_dead_process_keeps_its_id_for_the_reservation_then_gives_it_back(registry):
    """The restarted process must not get the killed one's id while the others still hold the dead participant."""
    killed = dead_pid()
    assert claim_participant_id(7, pid=killed, now=100.0, directory=registry) == 0
    # the restart: its claim notices the death and takes another id
    assert claim_participant_id(7, pid=os.getpid(), now=100.5, directory=registry) == 1
    release_participant_id(7, 1, pid=os.getpid(), directory=registry)
    assert claim_participant_id(7, pid=os.getpid(), now=100.5 + RESERVE_S - 0.1, directory=registry) == 1
    release_participant_id(7, 1, pid=os.getpid(), directory=registry)
    assert claim_participant_id(7, pid=os.getpid(), now=100.5 + RESERVE_S, directory=registry) == 0


def test_ids_taken_by_other_programs_are_skipped_and_a_full_range_leaves_the_choice_to_fast_dds(registry, monkeypatch):
    monkeypatch.setattr(discovery, "_port_free", lambda domain, k: k >= 3)
    assert claim_participant_id(7, pid=os.getpid(), directory=registry) == 3
    monkeypatch.setattr(discovery, "_port_free", lambda domain, k: False)
    assert claim_participant_id(7, pid=os.getppid(), directory=registry) is None
    env = {"ROS_DOMAIN_ID": "8", "ROS_AUTOMATIC_DISCOVERY_RANGE": "LOCALHOST"}
    use_discovery_profile(env)
    assert env == {"ROS_DOMAIN_ID": "8", "ROS_AUTOMATIC_DISCOVERY_RANGE": "LOCALHOST",
                   **{name: str(PROFILE) for name in PROFILE_VARIABLES}}


def test_a_damaged_registry_counts_as_empty(registry):
    (registry / "participants-domain7.json").write_text("{not json")
    assert claim_participant_id(7, pid=os.getpid(), directory=registry) == 0
    (registry / "participants-domain7.json").write_text('{"0": {"pid": "x"}, "1": 5}')
    assert claim_participant_id(7, pid=os.getppid(), directory=registry) == 0


def test_the_named_profile_sets_the_claimed_id_once_per_process(registry):
    env = {"ROS_DOMAIN_ID": "9", "ROS_AUTOMATIC_DISCOVERY_RANGE": "LOCALHOST"}
    use_discovery_profile(env)
    path = env[PROFILE_VARIABLES[0]]
    assert env == {"ROS_DOMAIN_ID": "9", "ROS_AUTOMATIC_DISCOVERY_RANGE": "LOCALHOST",
                   **{name: path for name in PROFILE_VARIABLES}}
    participant = ElementTree.parse(path).getroot().find("f:participant/f:rtps", NS)
    assert participant.find("f:participantID", NS).text == "0"
    assert participant.find("f:builtin/f:discovery_config/f:leaseDuration", NS) is not None  # the rest is PROFILE's
    assert user_data_addresses(path) == ["127.0.0.1"]
    use_discovery_profile(env)  # again, or inherited by a child that is this process: no second claim
    assert env[PROFILE_VARIABLES[0]] == path
    assert participant_profile(0, registry) == registry / "fastdds_profile-0.xml"


@pytest.mark.parametrize("claim_id", [True, False])
def test_beyond_this_host_the_named_copy_keeps_fast_dds_default_transports(registry, claim_id):
    """A subnet range (or static peers) must not announce 127.0.0.1: other hosts would send there."""
    env = {"ROS_DOMAIN_ID": "9", "ROS_AUTOMATIC_DISCOVERY_RANGE": "SUBNET"}
    use_discovery_profile(env, claim_id=claim_id)
    path = env[PROFILE_VARIABLES[0]]
    assert path == str(registry / f"fastdds_profile-{0 if claim_id else 'any'}-subnet.xml")
    assert user_data_addresses(path) == []
    rtps = ElementTree.parse(path).getroot().find("f:participant/f:rtps", NS)
    assert rtps.find("f:builtin/f:discovery_config/f:leaseDuration", NS) is not None  # the rest is PROFILE's
    assert (rtps.find("f:participantID", NS) is not None) is claim_id


def test_a_copy_an_older_version_wrote_is_rewritten(registry):
    stale = registry / "fastdds_profile-3.xml"
    stale.write_text(PROFILE.read_text().replace("<defaultUnicastLocatorList>", "<x>").replace(
        "</defaultUnicastLocatorList>", "</x>"))
    assert participant_profile(3, registry) == stale
    assert user_data_addresses(stale) == ["127.0.0.1"]
    assert ElementTree.parse(stale).getroot().find("f:participant/f:rtps/f:participantID", NS).text == "3"


def test_a_profile_pam_arm_named_for_a_parent_is_replaced_by_the_child_own(registry):
    local = {"ROS_AUTOMATIC_DISCOVERY_RANGE": "LOCALHOST"}
    env = {**local, **{name: str(registry / "fastdds_profile-0.xml") for name in PROFILE_VARIABLES}}
    claim_participant_id(0, pid=os.getppid(), directory=registry)  # the parent holds id 0
    use_discovery_profile(env)
    assert env == {**local, **{name: str(registry / "fastdds_profile-1.xml") for name in PROFILE_VARIABLES}}


@pytest.mark.parametrize("variable", PROFILE_VARIABLES)
def test_a_profile_file_the_user_names_wins(variable):
    env = {variable: "/etc/my_fastdds.xml"}
    use_discovery_profile(env)  # no claim either (nothing is written)
    assert env == {variable: "/etc/my_fastdds.xml"}


def test_a_process_that_asked_for_no_id_never_claims_one(registry):
    """A test process opens several contexts at once; an in-process tool there must not give it an id."""
    local = {"ROS_AUTOMATIC_DISCOVERY_RANGE": "LOCALHOST"}
    env = dict(local)
    use_discovery_profile(env, claim_id=False)
    assert env == {**local, **{name: str(PROFILE) for name in PROFILE_VARIABLES}}
    use_discovery_profile(env)
    assert env == {**local, **{name: str(PROFILE) for name in PROFILE_VARIABLES}}
    assert not list(registry.glob("participants-*.json"))



@pytest.mark.parametrize(("scope", "name"), [("LOCALHOST", None), ("SUBNET", "fastdds_profile-any-subnet.xml")])
def test_a_tool_gets_the_profile_without_an_id(registry, scope, name):
    """On loopback the shipped file itself (user data on UDP only), beyond this host the copy without its locators."""
    path = tool_profile({"ROS_AUTOMATIC_DISCOVERY_RANGE": scope})
    assert path == (PROFILE if name is None else registry / name)
    assert user_data_addresses(path) == (["127.0.0.1"] if name is None else [])
    assert ElementTree.parse(path).getroot().find("f:participant/f:rtps/f:participantID", NS) is None
    assert not list(registry.glob("participants-*.json"))  # no id claimed


def test_a_tool_keeps_the_profile_the_user_names(registry):
    local = {"ROS_AUTOMATIC_DISCOVERY_RANGE": "LOCALHOST"}
    assert tool_profile({**local, "FASTDDS_DEFAULT_PROFILES_FILE": "/etc/my_fastdds.xml"}) is None
    assert tool_profile({**local, PROFILE_VARIABLES[0]: str(PROFILE)}) == PROFILE  # pam_arm's, named for a parent
