"""What every node of the workspace does the same way: parameters, QoS, stamps, diagnostics, start-up.

Imported by the nodes of all four packages (gen3_sim is the one package they all depend on), so that a
parameter error, a stamp or a status reads the same everywhere. Pure helpers (no node state) only.
"""
from __future__ import annotations

import math
import re
import sys
from dataclasses import dataclass
from typing import Any, Callable, Sequence

import yaml

# --------------------------------------------------------------------------------------------
# Parameters
# --------------------------------------------------------------------------------------------


class ParameterError(ValueError):
    """A parameter (from a YAML file or the command line) that the node cannot use."""


@dataclass(frozen=True)
class Param:
    """One declared ROS parameter: default, documentation and a check of its value.

    ``check`` returns None when the value is good, else a phrase saying what is expected
    (e.g. "a number > 0"). The type is the default's type (int accepted where float is expected).
    ``range`` (lo, hi), inclusive, goes into the descriptor (FloatingPointRange / IntegerRange) of a scalar, so
    that tools show it and rclpy refuses a value outside it; the check enforces it too (also in YAML files).
    ``dynamic``: the node applies a change at run time (its on-set callback); every other parameter is declared
    read-only, so `ros2 param set` is refused with that reason instead of accepted and ignored.
    """

    default: Any
    description: str
    check: Callable[[Any], str | None] | None = None
    range: tuple | None = None
    dynamic: bool = False

    def problem(self, value) -> str | None:
        """What is wrong with a (type-coerced) value: the check's phrase or the range; None if good."""
        if self.check is not None:
            bad = self.check(value)
            if bad:
                return bad
        if self.range is not None and _is_number(value) and not self.range[0] <= value <= self.range[1]:
            return f"a value in [{self.range[0]}, {self.range[1]}]"
        return None

    @property
    def value(self):
        """The default as a parameter value: a tuple default as the list ROS hands back."""
        return list(self.default) if isinstance(self.default, tuple) else self.default


def defaults(spec: dict[str, Param]) -> dict[str, Any]:
    """Every parameter of a table at its default (as ``declare`` gives them with no file)."""
    return {k: p.value for k, p in spec.items()}


def positive(v) -> str | None:
    return None if _is_number(v) and v > 0 else "a number > 0"


def non_negative(v) -> str | None:
    return None if _is_number(v) and v >= 0 else "a number >= 0"


def one_of(*choices: str) -> Callable[[Any], str | None]:
    def check(v):
        return None if v in choices else "one of " + ", ".join(repr(c) for c in choices)

    return check


def each(check: Callable[[Any], str | None], length: int | None = None) -> Callable[[Any], str | None]:
    def check_list(v):
        if length is not None and len(v) != length:
            return f"a list of {length} values"
        for x in v:
            bad = check(x)
            if bad:
                return "a list of " + bad.replace("a number", "numbers")
        return None

    return check_list


def _is_number(v) -> bool:
    return isinstance(v, (int, float)) and not isinstance(v, bool) and math.isfinite(v)


def _type_name(default) -> str:
    if isinstance(default, bool):
        return "a boolean (true/false)"
    if isinstance(default, int):
        return "an integer"
    if isinstance(default, float):
        return "a number"
    if isinstance(default, str):
        return "a string"
    if isinstance(default, (list, tuple)):
        if default and isinstance(default[0], str):
            return "a list of strings"
        return "a list of numbers"
    return type(default).__name__


def _coerce(name: str, default, value, origin: str):
    """Value converted to the default's type, or ParameterError naming origin, key and expectation."""
    want = _type_name(default)
    if isinstance(default, bool):
        ok = isinstance(value, bool)
    elif isinstance(default, int):
        ok = isinstance(value, int) and not isinstance(value, bool)
    elif isinstance(default, float):
        ok = isinstance(value, (int, float)) and not isinstance(value, bool)
        value = float(value) if ok else value
    elif isinstance(default, str):
        ok = isinstance(value, str)
    elif isinstance(default, (list, tuple)):
        ok = isinstance(value, (list, tuple))
        if ok and default and isinstance(default[0], str):
            ok = all(isinstance(x, str) for x in value)
        elif ok:
            ok = all(isinstance(x, (int, float)) and not isinstance(x, bool) for x in value)
            value = [float(x) for x in value] if ok else value
    else:
        ok = True
    if not ok:
        raise ParameterError(f"{origin}: parameter '{name}' is {value!r}; expected {want}")
    return value


def validate(spec: dict[str, Param], values: dict[str, Any], origin: str) -> dict[str, Any]:
    """Check a {name: value} mapping against a spec: unknown keys, types, and each value's check."""
    out = {}
    for key in values:
        if key not in spec and key != "use_sim_time":
            known = ", ".join(sorted(spec))
            raise ParameterError(f"{origin}: unknown parameter '{key}'; this node knows: {known}")
    for name, p in spec.items():
        if name not in values:
            continue
        v = _coerce(name, p.default, values[name], origin)
        bad = p.problem(v)
        if bad:
            raise ParameterError(f"{origin}: parameter '{name}' is {values[name]!r}; expected {bad}")
        out[name] = v
    return out


def params_files_from_args(args: Sequence[str]) -> list[str]:
    """The --params-file arguments of a ROS command line."""
    files = []
    for i, a in enumerate(args):
        if a == "--params-file" and i + 1 < len(args):
            files.append(args[i + 1])
    return files


def check_params_file(path: str, node_name: str, spec: dict[str, Param]) -> dict[str, Any]:
    """Validate the section of a `node_name: ros__parameters:` YAML file that applies to this node.

    rclpy silently ignores unknown keys and converts nothing; this turns every mistake into one line
    naming the file, the key and what was expected.
    """
    try:
        with open(path) as f:
            doc = yaml.safe_load(f) or {}
    except OSError as e:
        raise ParameterError(f"{path}: cannot read parameter file ({e.strerror})") from None
    except yaml.YAMLError as e:
        raise ParameterError(f"{path}: not valid YAML ({str(e).splitlines()[0]})") from None
    if not isinstance(doc, dict):
        raise ParameterError(f"{path}: expected a mapping of node names to 'ros__parameters'")
    checked: dict[str, Any] = {}
    for key in ("/**", node_name, "/" + node_name):
        section = doc.get(key)
        if section is None:
            continue
        if not isinstance(section, dict) or not isinstance(section.get("ros__parameters"), dict):
            raise ParameterError(f"{path}: section '{key}' must hold a 'ros__parameters' mapping")
        values = section["ros__parameters"]
        if key == "/**":  # shared section: only the keys this node knows apply to it
            values = {k: v for k, v in values.items() if k in spec}
        checked.update(validate(spec, values, f"{path} [{key}]"))
    return checked


def check_params_files(paths: Sequence[str], node_name: str, spec: dict[str, Param],
                       check_values: Callable[[dict], Any] | None = None) -> None:
    """Every file as `check_params_file`, then ``check_values`` (which raises ValueError naming a parameter
    '...') on the merged values (defaults, then the files in order), so that a rule between keys (N_c <= N_p)
    is also reported at start-up with the file that set the key."""
    merged = defaults(spec)
    origin: dict[str, str] = {}
    for path in paths:
        values = check_params_file(path, node_name, spec)
        merged.update(values)
        origin.update({k: path for k in values})
    if check_values is None or not paths:
        return
    try:
        check_values(merged)
    except ValueError as e:
        m = re.search(r"parameter '(\w+)'", str(e))
        where = origin.get(m.group(1)) if m else None
        raise ParameterError(f"{where or paths[-1]} [{node_name}]: {e}") from None


def descriptor(p: Param):
    """The ParameterDescriptor of a Param: description, range, read-only unless dynamic."""
    from rcl_interfaces.msg import FloatingPointRange, IntegerRange, ParameterDescriptor

    d = ParameterDescriptor(description=p.description + ("" if p.dynamic else " (read-only at run time)"),
                            read_only=not p.dynamic)
    if p.range is not None and _is_number(p.default) and not isinstance(p.default, bool):
        lo, hi = p.range
        if isinstance(p.default, int):
            d.integer_range = [IntegerRange(from_value=int(lo), to_value=int(hi), step=1)]
        else:
            d.floating_point_range = [FloatingPointRange(from_value=float(lo), to_value=float(hi), step=0.0)]
    return d


def declare(node, spec: dict[str, Param]) -> dict[str, Any]:
    """Declare every parameter of ``spec`` on ``node`` (description, range, read-only) and return the checked
    values. A value outside its range is reported as a ParameterError, as any other bad value."""
    from rclpy.exceptions import InvalidParameterValueException

    values = {}
    for name, p in spec.items():
        default = p.value
        try:
            node.declare_parameter(name, default, descriptor(p))
        except InvalidParameterValueException:
            got = getattr(node, "_parameter_overrides", {}).get(name)  # what the files or command line gave
            shown = got.value if got is not None else "out of range"
            raise ParameterError(f"node '{node.get_name()}': parameter '{name}' is {shown!r}; expected "
                                 f"{p.problem(shown) or 'a value in its range'}") from None
        values[name] = node.get_parameter(name).value
    return validate(spec, values, f"node '{node.get_name()}'")


def check_update(spec: dict[str, Param], name: str, value, origin: str):
    """A run-time change of one parameter, type-coerced and checked: (value, None) or (None, the reason)."""
    p = spec.get(name)
    if p is None:
        return None, f"unknown parameter '{name}'"
    if not isinstance(value, (str, bytes, list, tuple)) and hasattr(value, "__len__"):
        value = list(value)  # a parameter service hands arrays as array('d') / numpy arrays
    try:
        v = _coerce(name, p.default, value, origin)
    except ParameterError as e:
        return None, str(e)
    bad = p.problem(v)
    if bad:
        return None, f"{origin}: parameter '{name}' is {value!r}; expected {bad}"
    return v, None


# --------------------------------------------------------------------------------------------
# Time and QoS
# --------------------------------------------------------------------------------------------


def stamp_to_ns(stamp) -> int:
    """builtin_interfaces/Time -> integer nanoseconds (exact: lockstep matches stamps by equality)."""
    return int(stamp.sec) * 1_000_000_000 + int(stamp.nanosec)


def ns_to_stamp(ns: int):
    from builtin_interfaces.msg import Time

    return Time(sec=int(ns // 1_000_000_000), nanosec=int(ns % 1_000_000_000))


def reliable_qos(depth: int = 1000, transient_local: bool = False):
    """Reliable, in-order, deep enough that a lockstep tick never drops a sample.

    transient_local: the writer hands its history (up to depth) to a reader that matches late. A writer's match
    with a reader and the reader's with the writer happen apart; whatever was sent between them is lost to a
    volatile reader (a recording once missed its tick 0 with both sides reported matched before it). The sim
    offers its evaluation outputs (end-effector pose, true T_m) this way and the recorder asks for them this way;
    volatile readers still match, but a late one may be handed that history too, so no control input is offered
    so.
    """
    from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy

    return QoSProfile(depth=depth, history=HistoryPolicy.KEEP_LAST, reliability=ReliabilityPolicy.RELIABLE,
                      durability=DurabilityPolicy.TRANSIENT_LOCAL if transient_local else DurabilityPolicy.VOLATILE)


def latched_qos():
    """Reliable, transient local, depth 1: a reader that matches after the one message still gets it."""
    from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy

    return QoSProfile(depth=1, history=HistoryPolicy.KEEP_LAST, reliability=ReliabilityPolicy.RELIABLE,
                      durability=DurabilityPolicy.TRANSIENT_LOCAL)


# --------------------------------------------------------------------------------------------
# Diagnostics
# --------------------------------------------------------------------------------------------

OK, WARN, ERROR, STALE = 0, 1, 2, 3


def diagnostic_array(stamp_ns: int, name: str, hardware_id: str, level: int, message: str, values: dict):
    """One diagnostic_msgs/DiagnosticArray with a single status; values are stringified key/values."""
    from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue

    st = DiagnosticStatus(level=bytes([level]), name=name, message=message, hardware_id=hardware_id)
    st.values = [KeyValue(key=str(k), value=_fmt(v)) for k, v in values.items()]
    arr = DiagnosticArray()
    arr.header.stamp = ns_to_stamp(stamp_ns)
    arr.status = [st]
    return arr


def _fmt(v) -> str:
    if isinstance(v, float):
        return repr(v)
    if isinstance(v, (list, tuple)):
        return "[" + ", ".join(_fmt(x) for x in v) + "]"
    return str(v)


# --------------------------------------------------------------------------------------------
# Start-up
# --------------------------------------------------------------------------------------------


def run_node(make_node: Callable[[], Any], node_name: str, spec: dict[str, Param], args=None,
             check_values: Callable[[dict], Any] | None = None) -> int:
    """The `main` of every node: init, check parameter files, spin under the EventsExecutor, clean exit.

    Bad parameters end in one line on stderr and exit code 2; SIGINT and SIGTERM end quietly with 0; a node
    that sets ``done = True`` (the sim at its ``duration_s``) ends the loop with its ``exit_code``.

    Why a loop of ``spin_once`` and our own signal handlers: the EventsExecutor's ``spin()`` stays in C++ and
    neither rclpy's SIGINT handler nor a Python one ever stops it, and rclpy's handler ignores SIGTERM; with a
    0.1 s timeout each ``spin_once`` returns to Python, so a signal ends the node within 0.1 s. Per message it
    costs the same (~37 us a publish-callback round trip here).
    """
    import signal

    import rclpy
    from rclpy.executors import ExternalShutdownException
    from rclpy.signals import SignalHandlerOptions

    from .entry import PENDING

    args = sys.argv if args is None else args
    stop = PENDING  # signals noted since the entry point's first line (usv_arm_common.entry), and from now on
    previous = {sig: signal.signal(sig, lambda signum, _f: stop.append(signum)) for sig in (signal.SIGINT, signal.SIGTERM)}
    if stop:
        code = _stopped(node_name, stop, "before start-up")
        stop.clear()
        return code
    try:
        check_params_files(params_files_from_args(args), node_name, spec, check_values)
    except ParameterError as e:
        print(f"{node_name}: {e}", file=sys.stderr)
        return 2
    rclpy.init(args=args, signal_handler_options=SignalHandlerOptions.NO)
    node = None
    try:
        node = make_node()
        if stop:
            return _stopped(node_name, stop, "during start-up")
        executor = make_executor()
        executor.add_node(node)
        node.get_logger().debug("built; spinning")  # a supervisor (or a test) can wait for this at debug level
        while not stop and not getattr(node, "done", False) and rclpy.ok():
            executor.spin_once(timeout_sec=0.1)
        if stop:
            return _stopped(node_name, stop, "")
    except ParameterError as e:
        print(f"{node_name}: {e}", file=sys.stderr)
        return 2
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    finally:
        if node is not None:
            node.destroy_node()
        rclpy.try_shutdown()
        for sig, handler in previous.items():
            signal.signal(sig, handler)
        stop.clear()  # noted and acted on (a test may call this again in the same process)
    return getattr(node, "exit_code", 0) or 0


def _stopped(node_name: str, stop: list, when: str) -> int:
    import signal

    print(f"{node_name}: stopped by {signal.Signals(stop[0]).name}" + (f" {when}" if when else ""), file=sys.stderr)
    return 0


def spin_until(nodes, until: Callable[[], bool], timeout: float = 20.0) -> bool:
    """Spin these nodes (in this process) until ``until()`` holds or ``timeout`` wall seconds pass; its last value.
    For tests and scripts that drive nodes in-process."""
    import time

    ex = make_executor()
    for n in nodes:
        ex.add_node(n)
    t0 = time.monotonic()
    try:
        while not until() and time.monotonic() - t0 < timeout:
            ex.spin_once(timeout_sec=0.05)
    finally:
        for n in nodes:
            ex.remove_node(n)
    return until()


def make_executor():
    """The EventsExecutor (about 4x cheaper per callback than SingleThreadedExecutor in these wheels)."""
    try:
        from rclpy.experimental.events_executor import EventsExecutor

        return EventsExecutor()
    except ImportError:  # pragma: no cover - older rclpy
        from rclpy.executors import SingleThreadedExecutor

        return SingleThreadedExecutor()
