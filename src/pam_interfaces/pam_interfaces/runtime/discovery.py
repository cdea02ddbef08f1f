"""How a pam_arm process announces itself to the DDS graph (Fast DDS participant profile).

Three things made starts and restarts slow here (loopback only, 2 shared cores), and the profile
mends them. The first two:

* **Late discovery.** Fast DDS announces a new participant 5 times, 100 ms apart, then every
  3 s. In about half the starts of three nodes beside a running ``pam-arm record`` the recorder
  discovered the simulator only at its first periodic announcement, 2.8-3.3 s late, so a volatile
  reader lost the first 3 s of ``joint_states``. With 30 announcements 100 ms apart, then one
  every 0.5 s, the same starts matched within 0.15 s in every try.
* **A restarted process on a dead one's ports.** Fast DDS gives a new participant the lowest
  free participant id, so a process started again after a SIGKILL takes the dead one's id and
  UDP/shared-memory ports while the running participants still hold the dead one (until its
  lease ends). Their samples then reached the new process's readers only 1.6-3.3 s after it
  started, though both sides had matched within 0.4 s (plain rclpy, a reliable topic answered
  sample by sample; with the dead participant's lease over before the new one started, or with
  a fresh id: 0.002-0.43 s). The heartbeat period made no difference.

So each process claims a participant id of its own in a small per-user registry
(:func:`claim_participant_id`): free, not held by a live pam_arm process, and not held by a
dead one within :data:`RESERVE_S` of its death being noticed (above :data:`LEASE_S`, the lease the
profile announces, after which the others have dropped the dead participant). Ids stay below
:data:`PARTICIPANT_IDS`: with ``ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST`` Fast DDS sends its
announcements to the ports of ids 0-31 only, so two participants both above that never meet.
A clean exit releases the id at once; a full registry leaves the choice to Fast DDS.

A third stalled every restart's discovery now and then: **a SIGKILLed participant's shared
memory.** A live participant keeps sending to a dead one's shared-memory port until its lease ends,
and each push waited there on the dead port's lock: the simulator's Fast DDS event
thread stood 0.6-2.3 s in ``SharedMemManager::Port::try_push`` (gdb), and its receive thread,
waiting behind it, took in a restarted controller's announcements only then. Beside a CPU hog 14 of
120 controller restarts took over 1 s, 6 over 2 s (longest 3.0 s); with user data on UDPv4
127.0.0.1 only, none of 120 took over 0.68 s. So while discovery stays on this host
(:func:`loopback_only`) the profile announces a UDPv4 127.0.0.1 unicast locator for user data and
opens no shared-memory port of its own; for a wider range (or static peers) the process's copy
drops that locator list and Fast DDS's default transports apply.

A fourth comes from outside the suite: **a participant that announces shared-memory locators**
(a ROS tool started without this profile). Under ``LOCALHOST`` rmw_fastrtps gives every
participant a shared-memory transport of its own choosing (no profile takes it out), so a node's
first send to such a participant opens that participant's port and checks its listeners first.
When another process checked them since their last wake-up, the check sleeps a third of its 1 s
timeout, 333 ms, in the sending thread and under the participant's send lock (gdb): every send of
the node waits, and the simulator's loop with it. A tool that names the profile announces UDP
only, and no node opens a port for it: :func:`tool_profile`, ``pam-arm env``.

:func:`use_discovery_profile` points Fast DDS at the profile with that id, unless the user already
names a profile file (``FASTRTPS_DEFAULT_PROFILES_FILE`` or ``FASTDDS_DEFAULT_PROFILES_FILE``):
theirs wins. A profile pam_arm named for a parent process (inherited by the nodes it starts) is
not the user's: the child claims its own id. Every pam_arm process calls it before ``rclpy.init``;
other middlewares ignore it.
"""
from __future__ import annotations

import atexit
from collections.abc import MutableMapping
import contextlib
import fcntl
import json
import os
from pathlib import Path
import re
import socket
import tempfile
import time
from typing import Final

__all__ = ["LEASE_S", "PARTICIPANT_IDS", "PROFILE", "PROFILE_VARIABLES", "RANGE_VARIABLE", "RESERVE_S",
           "claim_participant_id", "loopback_only", "participant_profile", "tool_profile", "use_discovery_profile"]

PROFILE: Final = Path(__file__).with_name("fastdds_profile.xml")
"""The profile: Fast DDS's defaults but user data on UDPv4 127.0.0.1, 30 initial announcements at
100 ms, then every 0.5 s, a :data:`LEASE_S` lease and a 100 ms writer heartbeat; no participant id
(Fast DDS chooses)."""
RANGE_VARIABLE: Final = "ROS_AUTOMATIC_DISCOVERY_RANGE"
"""The variable of ROS 2's automatic discovery range (rcl reads it at ``rclpy.init``)."""
LOOPBACK_RANGES: Final = ("LOCALHOST", "OFF")
"""The ``ROS_AUTOMATIC_DISCOVERY_RANGE`` values that keep discovery on this host."""
PROFILE_VARIABLES: Final = ("FASTRTPS_DEFAULT_PROFILES_FILE", "FASTDDS_DEFAULT_PROFILES_FILE")
"""The variables Fast DDS (2.x: the first; 3.x: the second) reads its default profile file from."""
PARTICIPANT_IDS: Final = 32
"""Participant ids [0, 32) the registry hands out: those whose ports localhost discovery probes."""
LEASE_S: Final = 5.0
"""The participant lease [s] :data:`PROFILE` announces: the others drop a dead participant after it."""
RESERVE_S: Final = 2 * LEASE_S
"""How long [s] a dead process's id stays reserved after its death is first noticed."""
_PORT_BASE, _DOMAIN_GAIN, _ID_GAIN, _METATRAFFIC_UNICAST = 7400, 250, 2, 10
"""RTPS's well-known port mapping: an id's metatraffic unicast port is 7400 + 250·domain + 10 + 2·id."""


def registry_dir() -> Path:
    """Return the per-user directory of the id registry and the per-id profiles."""
    return Path(tempfile.gettempdir()) / f"pam_arm-{os.getuid()}"


def _registry_file(domain: int, directory: Path | None) -> Path:
    """Return the registry of ROS domain ``domain`` (in ``directory``, default :func:`registry_dir`)."""
    return (registry_dir() if directory is None else directory) / f"participants-domain{domain}.json"


def _alive(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:
        return True
    return True


def _port_free(domain: int, participant_id: int) -> bool:
    """Whether no process (pam_arm or not) has bound the id's metatraffic unicast UDP port."""
    port = _PORT_BASE + _DOMAIN_GAIN * domain + _METATRAFFIC_UNICAST + _ID_GAIN * participant_id
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as probe:
        try:
            probe.bind(("0.0.0.0", port))
        except OSError:
            return False
    return True


def _read(path: Path) -> dict[str, dict[str, float | None]]:
    """Return the registry ({id: {"pid": pid, "dead_since": time or None}}); a damaged one counts as empty."""
    try:
        data = json.loads(path.read_text() or "{}")
    except (OSError, ValueError):
        return {}
    if not isinstance(data, dict):
        return {}
    return {k: v for k, v in data.items() if isinstance(v, dict) and isinstance(v.get("pid"), int)}


@contextlib.contextmanager
def _locked(path: Path):
    path.parent.mkdir(mode=0o700, parents=True, exist_ok=True)
    with open(path.with_suffix(".lock"), "a") as lock:
        fcntl.flock(lock, fcntl.LOCK_EX)
        try:
            yield
        finally:
            fcntl.flock(lock, fcntl.LOCK_UN)


def _write(path: Path, data: dict[str, dict[str, float | None]]) -> None:
    tmp = path.with_suffix(f".{os.getpid()}.tmp")
    tmp.write_text(json.dumps(data))
    os.replace(tmp, path)


def claim_participant_id(domain: int, pid: int | None = None, now: float | None = None,
                         directory: Path | None = None) -> int | None:
    """Claim a participant id for process ``pid`` in ROS domain ``domain``; None when none is available.

    The claim is released by :func:`release_participant_id` (at a clean exit) or, once ``pid`` has
    died, :data:`RESERVE_S` after a later claim noticed it.
    """
    pid = os.getpid() if pid is None else pid
    now = time.monotonic() if now is None else now
    path = _registry_file(domain, directory)
    with _locked(path):
        held = _read(path)
        for key, entry in list(held.items()):
            if entry["pid"] == pid or _alive(entry["pid"]):
                continue
            dead_since = entry.get("dead_since")
            if dead_since is None or not isinstance(dead_since, (int, float)) or dead_since > now:
                entry["dead_since"] = now
            elif now - dead_since >= RESERVE_S:
                del held[key]
        chosen = next((k for k in range(PARTICIPANT_IDS) if str(k) not in held and _port_free(domain, k)), None)
        if chosen is not None:
            held[str(chosen)] = {"pid": pid, "dead_since": None}
        _write(path, held)
    return chosen


def release_participant_id(domain: int, participant_id: int, pid: int | None = None,
                           directory: Path | None = None) -> None:
    """Give back ``participant_id`` if ``pid`` (default: this process) still holds it."""
    pid = os.getpid() if pid is None else pid
    path = _registry_file(domain, directory)
    with contextlib.suppress(OSError), _locked(path):
        held = _read(path)
        if held.get(str(participant_id), {}).get("pid") == pid:
            del held[str(participant_id)]
            _write(path, held)


def loopback_only(environ: MutableMapping[str, str]) -> bool:
    """Whether ``environ`` keeps discovery on this host: a range in :data:`LOOPBACK_RANGES`, no static peers."""
    return environ.get(RANGE_VARIABLE) in LOOPBACK_RANGES and not environ.get("ROS_STATIC_PEERS")


def participant_profile(participant_id: int | None, directory: Path | None = None, loopback: bool = True) -> Path:
    """Return a file of :data:`PROFILE` with ``participant_id`` set (None: Fast DDS chooses).

    ``loopback=False`` drops its user-data locator list (Fast DDS's default transports then apply).
    The file is :data:`PROFILE` itself for ``(None, True)``, else a copy in ``directory`` (default
    :func:`registry_dir`), written atomically whenever its text differs (a copy an older pam_arm wrote).
    """
    if participant_id is None and loopback:
        return PROFILE
    directory = registry_dir() if directory is None else directory
    text = PROFILE.read_text()
    if participant_id is not None:
        text = text.replace("<rtps>", f"<rtps>\n      <participantID>{participant_id}</participantID>", 1)
    if not loopback:
        text = re.sub(r"\n\s*<defaultUnicastLocatorList>.*?</defaultUnicastLocatorList>", "", text, count=1, flags=re.S)
    name = "any" if participant_id is None else participant_id
    path = directory / f"fastdds_profile-{name}{'' if loopback else '-subnet'}.xml"
    with contextlib.suppress(OSError):
        if path.read_text() == text:
            return path
    directory.mkdir(mode=0o700, parents=True, exist_ok=True)
    tmp = path.with_suffix(f".{os.getpid()}.tmp")
    tmp.write_text(text)
    os.replace(tmp, path)
    return path


def _ours(named: str) -> bool:
    """Whether a named profile file is one pam_arm named (for a parent process), not the user's."""
    path = Path(named)
    return path == PROFILE or path.parent == registry_dir()


def _user_named(environ: MutableMapping[str, str]) -> bool:
    """Whether ``environ`` names a profile file of the user's (which then wins over pam_arm's)."""
    named = [environ[name] for name in PROFILE_VARIABLES if environ.get(name)]
    return bool(named) and not all(_ours(value) for value in named)


def tool_profile(environ: MutableMapping[str, str]) -> Path | None:
    """Return the profile a ROS tool started from ``environ`` should name; None where the user names one.

    A tool (``ros2 topic echo``, rviz2) needs no participant id of its own (Fast DDS chooses), only
    the user-data locator: a participant that announces shared-memory locators makes every node's
    first send to it run Fast DDS's shared-memory port check (module docstring).
    """
    return None if _user_named(environ) else participant_profile(None, loopback=loopback_only(environ))


_claimed: dict[tuple[int, int], Path] = {}
"""This process's profile per (pid, domain): a second call (or a forked child's) claims no second id."""
_unclaimed: set[int] = set()
"""Processes that asked for no id once (``claim_id=False``): no later call claims one for them."""
_held: list[tuple[int, int, int]] = []
"""(domain, participant id, pid) of every id this process claimed and has not given back."""


def release_claims() -> None:
    """Give back every participant id this process claimed: at exit, or before an exit that skips ``atexit``."""
    while _held:
        release_participant_id(*_held.pop())


def _process_profile(environ: MutableMapping[str, str]) -> Path | None:
    """Return this process's profile: with an id of its own unless it asked for none or none is free.

    None (Fast DDS's defaults) only where no copy can be written for a range beyond this host.
    """
    loopback = loopback_only(environ)
    try:
        domain, pid = int(environ.get("ROS_DOMAIN_ID") or 0), os.getpid()
        if pid in _unclaimed:
            return participant_profile(None, loopback=loopback)
        if (pid, domain) not in _claimed:
            participant_id = claim_participant_id(domain, pid)
            if participant_id is None:
                return participant_profile(None, loopback=loopback)
            _claimed[pid, domain] = participant_profile(participant_id, loopback=loopback)
            if not _held:
                atexit.register(release_claims)
            _held.append((domain, participant_id, pid))
        return _claimed[pid, domain]
    except (OSError, ValueError):  # no writable temp dir, a bad ROS_DOMAIN_ID (rclpy says so): Fast DDS chooses
        return PROFILE if loopback else None


def use_discovery_profile(environ: MutableMapping[str, str] = os.environ, claim_id: bool = True) -> None:
    """Name a participant profile in ``environ`` unless the user names one (module docstring).

    ``claim_id=False`` names the profile without an id (:data:`PROFILE` itself on loopback), for a
    process that opens several ROS contexts at once (a test process): Fast DDS refuses a second
    participant of one process with the same id.
    It holds for the rest of the process (an in-process recorder, say, claims nothing then).
    """
    if not claim_id:
        _unclaimed.add(os.getpid())
    if _user_named(environ):
        return
    profile = _process_profile(environ)
    for name in PROFILE_VARIABLES:
        if profile is None:
            environ.pop(name, None)
        else:
            environ[name] = str(profile)
