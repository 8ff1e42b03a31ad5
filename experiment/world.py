"""Worlds: what lies between the simulation's truth and the controllers (config/worlds/<name>.yaml).

A world file holds a description, whether the state estimator runs, and per node the parameters the world sets
(on top of config/*.yaml, under the run's own). `base: <world>` starts from another world and changes what it
lists (node by node, key by key). Every key is checked against the node's own parameter table, so
a typo or a value out of range is one line naming the file and the key, never a silently different world.
"""
from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
WORLDS_DIR = ROOT / "config" / "worlds"
TOP_KEYS = {"base", "description", "estimator", "nodes"}


class WorldError(ValueError):
    """A world file the experiment cannot use: one line, exit code 2."""


@dataclass
class World:
    name: str
    path: Path
    description: str = ""
    estimator: bool = False
    nodes: dict = field(default_factory=dict)  # node name -> {param: value}

    def params(self, node: str) -> dict:
        return dict(self.nodes.get(node, {}))


def node_specs() -> dict:
    """Node name -> parameter table, for every node a world may configure."""
    from arm_mpc_controller.params import spec_for
    from gen3_sim.params import PARAMS as SIM
    from uncertainty_observer.params import PARAMS as OBSERVER
    from usv_motion_player.estimator_params import NODE_NAME as EST, PARAMS as ESTIMATOR
    from usv_motion_player.player_params import PARAMS as PLAYER

    specs = {"sim_node": SIM, "player_node": PLAYER, "observer_node": OBSERVER, EST: ESTIMATOR}
    for n in ("mpc_node", "ik_node", "dls_node"):
        specs[n] = spec_for(n)
    return specs


def available() -> list[str]:
    return sorted(p.stem for p in WORLDS_DIR.glob("*.yaml"))


def world_path(name_or_path: str) -> Path:
    p = Path(name_or_path)
    if p.suffix in (".yaml", ".yml") or "/" in name_or_path:
        return p
    return WORLDS_DIR / f"{name_or_path}.yaml"


def load_world(name_or_path: str, _seen: tuple = ()) -> World:
    import yaml

    from usv_arm_common.node_utils import ParameterError, validate

    path = world_path(name_or_path)
    if path.resolve() in _seen:
        raise WorldError(f"{path}: 'base' worlds form a loop ({' -> '.join(str(p) for p in _seen)})")
    if not path.is_file():
        raise WorldError(f"world '{name_or_path}': no file {path} (the worlds here: {', '.join(available())}; or "
                         f"give the path of your own)")
    try:
        doc = yaml.safe_load(path.read_text()) or {}
    except yaml.YAMLError as e:
        raise WorldError(f"{path}: not valid YAML ({str(e).splitlines()[0]})") from None
    if not isinstance(doc, dict):
        raise WorldError(f"{path}: expected a mapping with keys {', '.join(sorted(TOP_KEYS))}")
    unknown = set(doc) - TOP_KEYS
    if unknown:
        raise WorldError(f"{path}: unknown key '{sorted(unknown)[0]}'; a world has {', '.join(sorted(TOP_KEYS))}")
    parent = None
    if "base" in doc:
        if not isinstance(doc["base"], str):
            raise WorldError(f"{path}: key 'base' is {doc['base']!r}; expected the name or path of a world")
        base_ref = doc["base"] if "/" not in doc["base"] else str((path.parent / doc["base"]).resolve())
        try:
            parent = load_world(base_ref, _seen + (path.resolve(),))
        except WorldError as e:
            raise WorldError(f"{path}: key 'base': {e}") from None
    est = doc.get("estimator", parent.estimator if parent else False)
    if not isinstance(est, bool):
        raise WorldError(f"{path}: key 'estimator' is {est!r}; expected true or false")
    nodes = doc.get("nodes") or {}
    if not isinstance(nodes, dict):
        raise WorldError(f"{path}: key 'nodes' must map node names to their parameters")
    specs = node_specs()
    checked = {n: dict(v) for n, v in (parent.nodes if parent else {}).items()}
    for node, values in nodes.items():
        if node not in specs:
            raise WorldError(f"{path}: unknown node '{node}' under 'nodes'; a world configures "
                             f"{', '.join(sorted(specs))}")
        if not isinstance(values, dict):
            raise WorldError(f"{path}: nodes.{node} must map parameter names to values")
        try:
            checked.setdefault(node, {}).update(validate(specs[node], values, f"{path} [nodes.{node}]"))
        except ParameterError as e:
            raise WorldError(str(e)) from None
    desc = str(doc.get("description", parent.description if parent else ""))
    return World(name=path.stem, path=path, description=desc, estimator=est, nodes=checked)


__all__ = ["World", "WorldError", "load_world", "available", "WORLDS_DIR"]
