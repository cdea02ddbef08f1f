"""Start-up machinery shared by the pam_arm nodes.

* :func:`config_defaults` maps a YAML configuration (``config/paper.yaml`` layout) to
  defaults of the shared parameter schema, so a node started with only
  ``config_file`` behaves like the offline scenario of that file, while every
  parameter can still be overridden at launch (``--ros-args -p name:=value``);
* :func:`declare` declares schema parameters (and node-local ones) with those
  defaults, validates them at start, makes the ones a node cannot change while
  running read-only, and installs run-time validation;
* :func:`node_config` declares ``config_file`` and loads it; :func:`joint_names`
  checks the ``joint_names`` parameter against the configured arm;
* :func:`offer_message`, :func:`warn_decision` and :func:`create_guard_services`
  connect ``pressure_commands`` and the ``~/estop``/``~/reset`` services to a
  :class:`~pam_interfaces.command_guard.CommandGuard` (simulator and valve driver);
* :func:`run_node` is the body of every node's ``main()``: it turns an invalid
  parameter into one clear line on stderr and exit code 2 *before* the node
  creates any publisher, spins a ``SingleThreadedExecutor``, and shuts down
  cleanly on SIGINT/SIGTERM or when the node says it has finished.

rclpy is imported lazily (inside the functions that need it).
"""

from __future__ import annotations

import sys
import time
from collections.abc import Callable, Iterable, Mapping, Sequence
from typing import TYPE_CHECKING, Any, Final, Protocol

from pam_interfaces import topics
from pam_interfaces.command_guard import CommandGuard, Decision, RateLimiter
from pam_interfaces.layout import MessageError, unpack_pressures
from pam_interfaces.params import (
    ParameterError,
    ParamSpec,
    build_descriptor,
    coerce_parameter,
    get_spec,
    make_set_parameters_callback,
    validate_parameters,
)

if TYPE_CHECKING:  # pragma: no cover - typing only
    from rcl_interfaces.msg import SetParametersResult
    from rclpy.node import Node
    from rclpy.parameter import Parameter

__all__ = [
    "CONFIG_KEYS",
    "EXIT_FAILURE",
    "EXIT_INVALID",
    "EXIT_OK",
    "ManagedNode",
    "config_defaults",
    "create_guard_services",
    "declare",
    "joint_names",
    "node_config",
    "offer_message",
    "run_node",
    "steady_clock",
    "warn_decision",
]

EXIT_OK: Final[int] = 0
EXIT_FAILURE: Final[int] = 1
"""A node failed while running (e.g. a hardware backend raised)."""
EXIT_INVALID: Final[int] = 2
"""Invalid parameter or configuration at start (same code as ``pam-arm``'s invalid config)."""

CONFIG_KEYS: Final[dict[str, tuple[tuple[str, ...], ...]]] = {
    "controller_type": (("controller", "type"),),
    "p0_pa": (("controller", "p0_pa"),),
    "p_min_pa": (("controller", "p_min_pa"),),
    "p_max_pa": (("controller", "p_max_pa"), ("plant", "p_max_pa")),
    "control_rate_hz": (("simulation", "rate_hz"),),
    **{g: (("controller", "gains", g),) for g in ("c1", "c2", "k1", "k2", "k", "rho", "phi_c", "gamma0")},
}
"""Schema parameter → config key paths; the first path present (and not null) wins.

``p_max_pa`` falls back to the plant's supply limit ``plant.p_max_pa`` when the
controller has no command limit (the paper's ideal configuration): a valve cannot
command more than its supply. ``p_min_pa`` falls back to the schema default 0 Pa
(gauge: a valve vents to atmosphere, it cannot command a vacuum). ``joint_names``
defaults to ``joint1..jointN`` with N = the number of ``arm.links``.
"""

_SLEEP_POLL_S: Final[float] = 0.1
_LINGER_S: Final[float] = 0.2


def steady_clock() -> float:
    """Seconds of the monotonic clock used by watchdogs and pacing (never jumps)."""
    return time.monotonic()


def _lookup(cfg: Mapping[str, Any], path: Sequence[str]) -> Any:
    node: Any = cfg
    for key in path:
        if not isinstance(node, Mapping) or node.get(key) is None:
            return None
        node = node[key]
    return node


def _scalar(name: str, value: Any, where: str) -> Any:
    """A config value as one parameter value (a uniform list collapses to its element)."""
    if isinstance(value, (list, tuple)):
        flat = [v for row in value for v in (row if isinstance(row, (list, tuple)) else [row])]
        if not flat or any(v != flat[0] for v in flat):
            raise ParameterError(
                name, value, "one value for every joint and muscle",
                f"config key {where} is per-joint/per-muscle; the nodes take a single value",
            )
        return flat[0]
    return value


def config_defaults(cfg: Mapping[str, Any] | None) -> dict[str, Any]:
    """Return schema parameter defaults taken from a configuration mapping.

    Parameters
    ----------
    cfg : mapping or None
        A loaded YAML configuration (``pam_model.config.load_config``). The model
        and scenario sections themselves are validated by the cores; only the keys
        of :data:`CONFIG_KEYS` and the number of ``arm.links`` are read here.

    Returns
    -------
    dict
        ``{parameter: canonical value}`` for every parameter the config sets.

    Raises
    ------
    ParameterError
        If a config value is out of the parameter's range or is per-joint where the
        parameter is one number; the message names the parameter and the config key.
    """
    cfg = cfg or {}
    out: dict[str, Any] = {}
    for name, paths in CONFIG_KEYS.items():
        for path in paths:
            value = _lookup(cfg, path)
            if value is None:
                continue
            where = ".".join(path)
            try:
                out[name] = coerce_parameter(name, _scalar(name, value, where))
            except ParameterError as exc:
                raise ParameterError(exc.name, exc.value, exc.allowed, f"from config key {where}") from None
            break
    links = _lookup(cfg, ("arm", "links"))
    if isinstance(links, list) and links:
        out["joint_names"] = list(topics.default_joint_names(len(links)))
    return out


def declare(
    node: Node,
    names: Iterable[str],
    defaults: Mapping[str, Any] | None = None,
    *,
    fixed: Iterable[str] = (),
    local: Iterable[ParamSpec] = (),
) -> dict[str, Any]:
    """Declare schema and node-local parameters, validate them and guard later changes.

    Parameters
    ----------
    node : rclpy.node.Node
    names : iterable of str
        Schema parameters (:data:`pam_interfaces.params.PARAMETERS`) the node uses.
    defaults : mapping, optional
        Defaults replacing the schema's (e.g. :func:`config_defaults`); launch
        overrides still take precedence.
    fixed : iterable of str
        Parameters the node reads only at start: declared read-only, so a later
        ``ros2 param set`` is refused by ROS with a reason instead of being ignored.
    local : iterable of ParamSpec
        Node-specific parameters, validated by the same rules (their own ranges).

    Returns
    -------
    dict
        ``{name: canonical value}`` of every declared parameter.

    Raises
    ------
    ParameterError
        Naming the first invalid parameter (type, range, choices or a relation such
        as ``p_min_pa <= p0_pa <= p_max_pa``).
    """
    schema = list(names)
    specs = [get_spec(n) for n in schema] + list(local)
    fixed = set(fixed)
    defaults = dict(defaults or {})
    values: dict[str, Any] = {}
    for spec in specs:
        descriptor = build_descriptor(spec)
        descriptor.read_only = spec.read_only or spec.name in fixed
        default = defaults.get(spec.name, spec.default)
        node.declare_parameter(spec.name, default, descriptor)
        values[spec.name] = coerce_parameter(spec.name, node.get_parameter(spec.name).value, spec)
    validate_parameters({n: values[n] for n in schema})
    node.add_on_set_parameters_callback(make_set_parameters_callback(node, schema))
    local_specs = {s.name: s for s in local}
    if local_specs:
        node.add_on_set_parameters_callback(_local_callback(local_specs))
    return values


def joint_names(value: Sequence[str], n_joints: int) -> tuple[str, ...]:
    """The ``joint_names`` parameter checked against the configured number of joints.

    Raises
    ------
    ParameterError
        Naming ``joint_names`` if the list is invalid or its length is not ``n_joints``.
    """
    try:
        return topics.resolve_joint_names(value, n_joints)
    except ValueError as exc:
        raise ParameterError("joint_names", list(value), f"{n_joints} unique names", str(exc)) from None


def node_config(node: Node) -> tuple[str, dict[str, Any]]:
    """Declare the read-only ``config_file`` parameter and load that YAML file.

    An empty ``config_file`` means the paper's configuration
    (``pam_model.config.default_config_path``). The file is read with
    ``pam_model.config.load_config``, imported here, lazily, so that pam_interfaces
    itself depends on no other pam_arm package at import time.

    Returns
    -------
    (str, dict)
        The path used and the loaded mapping.

    Raises
    ------
    ParameterError
        If the file cannot be found or read (naming ``config_file``).
    """
    from pam_model.config import ConfigError, default_config_path, load_config

    path = declare(node, ["config_file"])["config_file"]
    try:
        if not path:
            path = str(default_config_path())
        return path, load_config(path)
    except (ImportError, ConfigError) as exc:
        raise ParameterError("config_file", path, "a readable YAML configuration file", str(exc)) from None


def _local_callback(specs: Mapping[str, ParamSpec]) -> Callable[[list[Parameter]], SetParametersResult]:
    from rcl_interfaces.msg import SetParametersResult

    def callback(params: list[Parameter]) -> SetParametersResult:
        try:
            for p in params:
                if p.name in specs:
                    coerce_parameter(p.name, p.value, specs[p.name])
        except ParameterError as exc:
            return SetParametersResult(successful=False, reason=str(exc))
        return SetParametersResult(successful=True)

    return callback


def offer_message(guard: CommandGuard, msg: Any, now_s: float) -> Decision:
    """Unpack a ``pressure_commands`` message and offer it to ``guard``.

    A message that fails :func:`~pam_interfaces.layout.unpack_pressures` is recorded
    with ``guard.reject`` (so counters and rate-limited warnings cover it); the
    previous command stays in force either way.
    """
    try:
        values = unpack_pressures(msg, guard.n_joints)
    except MessageError as exc:
        return guard.reject(str(exc), now_s)
    return guard.offer(values, now_s)


def warn_decision(node: Node, decision: Decision, what: str) -> None:
    """Log a guard decision's reason, only when the guard's rate limiter allows it."""
    if decision.warn:
        extra = f" ({decision.suppressed} similar suppressed)" if decision.suppressed else ""
        node.get_logger().warning(f"{what}: {decision.reason}{extra}")


def create_guard_services(node: Node, guard: CommandGuard, on_estop: Callable[[], None] | None = None) -> None:
    """Create the ``~/estop`` and ``~/reset`` ``std_srvs/Trigger`` services of a guard.

    ``~/estop`` latches the e-stop (vent; success always true) and then calls
    ``on_estop``; ``~/reset`` clears it (success = whether one was latched; after a
    reset the guard waits for a fresh command).
    """
    from std_srvs.srv import Trigger

    def estop(request: Any, response: Any) -> Any:
        guard.estop("e-stop service")
        node.get_logger().error("E-STOP latched: every muscle vented until ~/reset")
        if on_estop is not None:
            on_estop()
        response.success = True
        response.message = "e-stop latched: muscles vented until reset"
        return response

    def reset(request: Any, response: Any) -> Any:
        response.success = guard.reset()
        response.message = ("e-stop cleared; waiting for a new pressure command" if response.success
                            else "no e-stop was latched; nothing changed")
        node.get_logger().info(response.message)
        return response

    node.create_service(Trigger, topics.ESTOP_SERVICE, estop)
    node.create_service(Trigger, topics.RESET_SERVICE, reset)


class ManagedNode(Protocol):
    """What :func:`run_node` needs from a node besides ``rclpy.node.Node``."""

    finished: bool
    """Set by the node when its work is done (e.g. the simulated duration is over)."""
    exit_code: int
    """Process exit code to return once ``finished`` (0 = success)."""

    def close(self) -> None:
        """Bring outputs to a safe state before the node is destroyed."""


def _startup_errors() -> tuple[type[BaseException], ...]:
    from rclpy.exceptions import (
        InvalidParameterTypeException,
        InvalidParameterValueException,
        ParameterException,
    )

    # ValueError covers ParameterError, ConfigError and MessageError.
    return (ValueError, InvalidParameterTypeException, InvalidParameterValueException, ParameterException)


def run_node(factory: Callable[[], Any], name: str, args: Sequence[str] | None = None) -> int:
    """Initialise rclpy, build a node, spin it and shut down cleanly.

    Parameters
    ----------
    factory : callable
        Builds the node (a ``rclpy.node.Node`` following :class:`ManagedNode`). It
        must validate every parameter before creating publishers, so that an
        invalid start moves nothing.
    name : str
        Node name used in the start-up error message.
    args : sequence of str, optional
        Command-line arguments (``--ros-args ...``); default ``sys.argv``.

    Returns
    -------
    int
        :data:`EXIT_INVALID` on invalid arguments, parameters or configuration, the node's
        ``exit_code`` when it finished, :data:`EXIT_OK` after SIGINT/SIGTERM.
    """
    import rclpy
    from rclpy.executors import ExternalShutdownException, SingleThreadedExecutor
    from rclpy.impl.implementation_singleton import rclpy_implementation

    try:
        rclpy.init(args=list(sys.argv if args is None else args))
    except rclpy_implementation.RCLError as exc:  # e.g. an unparsable -p override
        print(f"{name}: invalid command-line arguments: {exc}", file=sys.stderr, flush=True)
        return EXIT_INVALID
    node = None
    try:
        try:
            node = factory()
        except _startup_errors() as exc:
            print(f"{name}: invalid parameter or configuration: {exc}", file=sys.stderr, flush=True)
            return EXIT_INVALID
        executor = SingleThreadedExecutor()
        executor.add_node(node)
        errors = RateLimiter(1.0)
        try:
            while rclpy.ok() and not node.finished:
                try:
                    executor.spin_once(timeout_sec=_SLEEP_POLL_S)
                except (KeyboardInterrupt, ExternalShutdownException):
                    raise
                except Exception as exc:  # noqa: BLE001 - a callback raised (e.g. rclpy's own
                    # time source on a /clock message with negative seconds): one bad message
                    # must not kill the node; its timers (watchdog) keep running
                    allowed, suppressed = errors.check(time.monotonic())
                    if allowed:
                        extra = f" ({suppressed} more suppressed)" if suppressed else ""
                        node.get_logger().error(f"callback failed, message dropped: {type(exc).__name__}: {exc}{extra}")
            if node.finished:  # let the last messages reach their readers
                end = time.monotonic() + _LINGER_S
                while rclpy.ok() and time.monotonic() < end:
                    executor.spin_once(timeout_sec=_LINGER_S / 4)
        except (KeyboardInterrupt, ExternalShutdownException):
            return EXIT_OK
        return int(node.exit_code) if node.finished else EXIT_OK
    finally:
        if node is not None:
            node.close()
            node.destroy_node()
        rclpy.try_shutdown()

