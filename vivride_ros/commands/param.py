"""`vivride param list|get|set|dump`: a running node's parameters, without a `ros2` CLI."""

from __future__ import annotations

import argparse
import difflib
import sys
from collections.abc import Sequence
from typing import Any

from .play import _seconds

#: rcl_interfaces/ParameterType ids -> our names for them
_TYPE_NAMES = {1: "bool", 2: "integer", 3: "double", 4: "string", 6: "bool_array",
               7: "integer_array", 8: "double_array", 9: "string_array"}
_WORDS = {"true": True, "false": False}


def register(sub: argparse._SubParsersAction) -> None:
    common = argparse.ArgumentParser(add_help=False)
    common.add_argument("--ns", default="", metavar="NS", help="the node's namespace, e.g. /bridge_a")
    common.add_argument("--node", default="vivride", metavar="NAME",
                        help="the node's name (default vivride; as remapped with -r __node:=NAME)")
    common.add_argument("--timeout", type=_seconds, default=10.0, metavar="S",
                        help="how long to wait for the node's parameter services (default 10)")
    p = sub.add_parser(
        "param", help="list, get, set (atomically) or dump a running node's parameters",
        description=(
            "Read or change the parameters of a running vivride node through its ROS parameter "
            "services (there is no `ros2 param` here). `set` changes all the parameters given in "
            "one atomic call: the node takes all or none, so a pair that must keep its order "
            "(estimator.amplitude_off_m <= estimator.amplitude_on_m, ...) can move together. "
            "Values are typed as the parameter is declared (an integer literal is taken for a "
            "float parameter, a list as [a, b] or a,b). While the node runs only the parameters "
            "that `vivride node --list-parameters` marks settable change (at the next update); "
            "a managed node that is unconfigured takes any."),
        epilog="examples: vivride param list --ns /bridge_a; vivride param get --ns /bridge_a "
               "hold_s ovtv_limit; vivride param set --ns /bridge_a estimator.amplitude_on_m=0.01 "
               "estimator.amplitude_off_m=0.005; vivride param dump --ns /bridge_a > node.yaml "
               "(a --params-file the node accepts). Exit status: 0 done; 1 the node refused (its "
               "reason is printed) or no node answered; 2 bad arguments (an unknown parameter, "
               "a value not of the parameter's type).")
    acts = p.add_subparsers(dest="action", metavar="ACTION", required=True)
    a = acts.add_parser("list", parents=[common], help="every parameter with its value",
                        description="Print every parameter of the node as `name = value`, "
                                    "the ones settable while it runs marked `# runtime`.")
    a.set_defaults(func=run)
    a = acts.add_parser("get", parents=[common], help="the values of NAME...",
                        description="Print `name = value` for each NAME.")
    a.add_argument("names", nargs="+", metavar="NAME")
    a.set_defaults(func=run)
    a = acts.add_parser("set", parents=[common], help="set NAME=VALUE... in one atomic call",
                        description="Set every NAME=VALUE given in one atomic call "
                                    "(SetParametersAtomically): all are taken or none. On a "
                                    "refusal the node's reason is printed (exit 1).")
    a.add_argument("names", nargs="+", metavar="NAME=VALUE")
    a.set_defaults(func=run)
    a = acts.add_parser("dump", parents=[common], help="print a parameters file of the values",
                        description="Print the node's parameters as a parameters file (YAML, "
                                    "`/**: ros__parameters:`) that `vivride node --ros-args "
                                    "--params-file FILE` and `vivride replay --params FILE` accept.")
    a.set_defaults(func=run)


def declared_type(name: str, node_type: int | None = None) -> str:
    """The type a value for ``name`` is given as: vivride's own parameters as their defaults are
    (so an integer literal is a float for a float parameter, as the node takes it), others as
    the node declares them (``node_type``: rcl_interfaces/ParameterType)."""
    from ..settings import all_defaults, value_type

    defaults = all_defaults()
    if name in defaults:
        return value_type(defaults[name])
    return _TYPE_NAMES.get(node_type or 0, "string")


def typed_value(text: str, kind: str) -> Any:
    """``text`` as a value of ``kind`` (:func:`declared_type`); ValueError says what it must be."""
    t = text.strip()
    if kind == "string":
        return text
    if kind.endswith("_array"):
        inner = t[1:-1] if t.startswith("[") and t.endswith("]") else t
        items = [x.strip() for x in inner.split(",")] if inner.strip() else []
        if kind == "string_array":
            items = [x[1:-1] if len(x) >= 2 and x[0] == x[-1] and x[0] in "'\"" else x for x in items]
            if not all(items):
                raise ValueError("a list of names, e.g. [sedan, truck] or sedan,truck")
            return items
        return [typed_value(x, kind[:-len("_array")]) for x in items]
    if kind == "bool":
        if t.lower() not in _WORDS:
            raise ValueError("true or false")
        return _WORDS[t.lower()]
    if kind == "integer":
        try:
            return int(t)
        except ValueError:
            raise ValueError("an integer") from None
    try:
        return float(t)
    except ValueError:
        raise ValueError("a number") from None


def _shown(value: Any) -> str:
    from ..settings import yaml_value

    return yaml_value(value)


def run(args: argparse.Namespace, client: Any = None) -> int:
    """The command; ``client``: a :class:`~vivride_ros.commands.rosclient.Session` to use
    (default: one of its own)."""
    from .common import fail
    from .rosclient import ClientFault, check_node_name, session, target_node

    prog = "vivride param"
    try:
        check_node_name(args.ns, args.node)
        wanted = _parse_items(args.action, getattr(args, "names", []))
        target = target_node(args.ns, args.node)
        if client is not None:
            return _run(args, client, target, wanted)
        with session("vivride_param", args.ros_args) as own:
            return _run(args, own, target, wanted)
    except ClientFault as exc:
        return fail(prog, str(exc), exc.code)


def _parse_items(action: str, items: Sequence[str]) -> dict[str, str | None]:
    """NAME or NAME=VALUE arguments -> name -> value text (None for get)."""
    from .rosclient import ClientFault

    out: dict[str, str | None] = {}
    for item in items:
        name, eq, value = item.partition("=")
        name = name.strip()
        if not name:
            raise ClientFault(f"{item!r}: give a parameter name", 2)
        if action == "set" and not eq:
            raise ClientFault(f"{item!r}: give NAME=VALUE", 2)
        if action == "get" and eq:
            raise ClientFault(f"{item!r}: `get` takes names only (`set` takes NAME=VALUE)", 2)
        out[name] = value if eq else None
    return out


def _run(args: argparse.Namespace, client: Any, target: str, wanted: dict[str, str | None]) -> int:
    from rclpy.parameter import Parameter, parameter_value_to_python
    from rclpy.parameter_client import AsyncParameterClient

    from ..settings import all_defaults, node_yaml_text, runtime_parameters
    from .rosclient import ClientFault

    wait = client.wait
    params_client = AsyncParameterClient(client.node, target)
    if not client.spin_until(params_client.services_are_ready, args.timeout):
        raise ClientFault(f"no node answers on {target}/get_parameters (is it running, in "
                          f"namespace {args.ns or '/'}?)")
    names = list(wait(params_client.list_parameters(), args.timeout,
                          f"{target}/list_parameters").result.names)
    unknown = [n for n in wanted if n not in names]
    if unknown:
        close = difflib.get_close_matches(unknown[0], names, n=1)
        hint = f" (did you mean {close[0]}?)" if close else ""
        raise ClientFault(f"{unknown[0]}: {target} has no such parameter{hint}; `vivride param "
                          f"list --ns {args.ns or '/'}` names them", 2)
    if args.action == "set":
        types = wait(params_client.get_parameter_types(list(wanted)), args.timeout,
                         f"{target}/get_parameter_types").types
        params = []
        for (name, text), node_type in zip(wanted.items(), types):
            kind = declared_type(name, node_type)
            try:
                value = typed_value(text or "", kind)
            except ValueError as exc:
                raise ClientFault(f"{name}={text}: {name} must be {exc}", 2) from None
            params.append(Parameter(name, value=value))
        res = wait(params_client.set_parameters_atomically(params), args.timeout,
                       f"{target}/set_parameters_atomically").result
        if not res.successful:
            raise ClientFault(f"{target} refused: {res.reason or 'no reason given'}")
        done = ", ".join(f"{p.name} = {_shown(p.value)}" for p in params)
        print(f"set {done} on {target}")
        return 0
    shown = list(wanted) if args.action == "get" else sorted(names)
    values = wait(params_client.get_parameters(shown), args.timeout,
                      f"{target}/get_parameters").values
    if len(values) != len(shown):
        raise ClientFault(f"{target}/get_parameters: answered {len(values)} of {len(shown)} values")
    got = {n: parameter_value_to_python(v) for n, v in zip(shown, values)}
    if args.action == "dump":
        ours = {n: v for n, v in got.items() if n in all_defaults()}
        extra = {"use_sim_time": got["use_sim_time"]} if "use_sim_time" in got else {}
        header = [f"# Parameters of {target} (`vivride param dump`), for `vivride node --ros-args "
                  "--params-file FILE`", "# or `vivride replay --params FILE`."]
        sys.stdout.write(node_yaml_text(ours, extra, header))
        return 0
    runtime = set(runtime_parameters())
    for name, value in got.items():
        mark = "  # runtime" if args.action == "list" and name in runtime else ""
        print(f"{name} = {_shown(value)}{mark}")
    return 0
