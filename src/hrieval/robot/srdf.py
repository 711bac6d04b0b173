"""MoveIt SRDF: planning groups, disabled collision pairs, end effectors and named states of a URDF robot.

:func:`load_robot_srdf` loads a URDF with its SRDF into a :class:`~hrieval.robot.model.RobotModel` whose joint
vector is the SRDF planning group's joints; every other actuated joint (a gripper's) is frozen at a stored
value (a named state, a given value, or 0 clipped into its limits) and becomes a fixed joint. The SRDF's
``disable_collisions`` pairs join the model's adjacent-link pairs.

Group semantics follow MoveIt's SRDF documentation: a ``chain`` includes the joints from ``base_link`` to
``tip_link``; a ``joint`` includes that joint; a ``link`` includes its parent joint; a ``group`` includes a
subgroup's joints. Only actuated (revolute, continuous, prismatic) joints enter the joint vector, in the
URDF's tree order.
"""

from __future__ import annotations

import dataclasses
import xml.etree.ElementTree as ET
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from hrieval.errors import RobotModelError
from hrieval.robot.model import RobotModel, load_robot


@dataclass(frozen=True)
class GroupSpec:
    """One ``<group>`` of an SRDF as written (names not yet checked against a URDF)."""

    name: str
    chains: tuple[tuple[str, str], ...] = ()
    """(base_link, tip_link) of each ``<chain>``."""
    joints: tuple[str, ...] = ()
    links: tuple[str, ...] = ()
    subgroups: tuple[str, ...] = ()


@dataclass(frozen=True)
class EndEffector:
    name: str
    parent_link: str
    group: str
    parent_group: str = ""


@dataclass(frozen=True)
class Srdf:
    """The parts of an SRDF hrieval uses."""

    path: Path
    robot_name: str
    groups: dict[str, GroupSpec]
    group_states: dict[str, dict[str, dict[str, float]]]
    """group -> state name -> joint -> value."""
    end_effectors: tuple[EndEffector, ...]
    disabled_pairs: frozenset[frozenset[str]]
    passive_joints: tuple[str, ...]


def _attr(path: Path, el: ET.Element, name: str, where: str) -> str:
    value = el.get(name)
    if not value:
        raise RobotModelError(f"SRDF {path}: <{el.tag}> in {where} has no {name!r} attribute")
    return value


def parse_srdf(path: str | Path) -> Srdf:
    """Parse an SRDF file; raises :class:`RobotModelError` naming the file and the element that is wrong."""
    path = Path(path)
    if not path.is_file():
        raise RobotModelError(f"SRDF {path} does not exist")
    try:
        root = ET.parse(path).getroot()
    except ET.ParseError as exc:
        raise RobotModelError(f"SRDF {path}: not well-formed XML ({exc})") from None
    if root.tag != "robot":
        raise RobotModelError(f"SRDF {path}: root element is <{root.tag}>, expected <robot>")
    groups: dict[str, GroupSpec] = {}
    for g in root.findall("group"):
        name = _attr(path, g, "name", "<robot>")
        where = f"group {name!r}"
        groups[name] = GroupSpec(
            name=name,
            chains=tuple(
                (_attr(path, c, "base_link", where), _attr(path, c, "tip_link", where)) for c in g.findall("chain")
            ),
            joints=tuple(_attr(path, j, "name", where) for j in g.findall("joint")),
            links=tuple(_attr(path, k, "name", where) for k in g.findall("link")),
            subgroups=tuple(_attr(path, s, "name", where) for s in g.findall("group")),
        )
    states: dict[str, dict[str, dict[str, float]]] = {}
    for s in root.findall("group_state"):
        name = _attr(path, s, "name", "<robot>")
        group = _attr(path, s, "group", f"group_state {name!r}")
        values = {}
        for j in s.findall("joint"):
            jn = _attr(path, j, "name", f"group_state {name!r}")
            raw = _attr(path, j, "value", f"group_state {name!r}")
            try:
                values[jn] = float(raw.split()[0])
            except ValueError:
                raise RobotModelError(
                    f"SRDF {path}: group_state {name!r} joint {jn!r} value {raw!r} is not a number"
                ) from None
        states.setdefault(group, {})[name] = values
    ees = tuple(
        EndEffector(
            name=_attr(path, e, "name", "<robot>"),
            parent_link=_attr(path, e, "parent_link", "end_effector"),
            group=_attr(path, e, "group", "end_effector"),
            parent_group=e.get("parent_group", ""),
        )
        for e in root.findall("end_effector")
    )
    pairs = frozenset(
        frozenset((_attr(path, d, "link1", "disable_collisions"), _attr(path, d, "link2", "disable_collisions")))
        for d in root.iter("disable_collisions")
    )
    passive = tuple(_attr(path, p, "name", "passive_joint") for p in root.iter("passive_joint"))
    return Srdf(path, root.get("name", ""), groups, states, ees, pairs, passive)


def _joint_chain(model: RobotModel, base: str, tip: str) -> list[int]:
    """Link indices strictly below ``base`` down to ``tip`` (their parent joints form the chain)."""
    bi, ti = model.link_index(base), model.link_index(tip)
    out, i = [], ti
    while i != bi:
        if i < 0:
            raise RobotModelError(f"link {tip!r} is not below link {base!r} in the URDF")
        out.append(i)
        i = int(model.link_parent[i])
    return out[::-1]


def group_joint_links(srdf: Srdf, model: RobotModel, group: str, _seen: tuple[str, ...] = ()) -> set[int]:
    """Indices of the links whose parent joints belong to ``group`` (recursively through subgroups)."""
    if group not in srdf.groups:
        raise RobotModelError(
            f"SRDF {srdf.path}: no group {group!r}; groups: {', '.join(sorted(srdf.groups)) or '(none)'}"
        )
    if group in _seen:
        raise RobotModelError(f"SRDF {srdf.path}: group {group!r} includes itself")
    spec = srdf.groups[group]
    by_joint = {}
    # The parent joint of link i is named in the URDF; RobotModel keeps actuated names only, so match those.
    for i in range(len(model.link_names)):
        if model.link_joint[i] >= 0:
            by_joint[model.joint_names[model.link_joint[i]]] = i
    links: set[int] = set()
    try:
        for base, tip in spec.chains:
            links.update(_joint_chain(model, base, tip))
        for name in spec.links:
            links.add(model.link_index(name))
    except RobotModelError as exc:
        raise RobotModelError(f"SRDF {srdf.path}: group {group!r}: {exc}") from None
    for name in spec.joints:
        if name in by_joint:
            links.add(by_joint[name])
        elif name not in model.fixed_joint_names:
            raise RobotModelError(f"SRDF {srdf.path}: group {group!r} names joint {name!r}, which the URDF lacks")
    for sub in spec.subgroups:
        links |= group_joint_links(srdf, model, sub, (*_seen, group))
    return links


def _joint_transform(axis: np.ndarray, value: float, prismatic: bool) -> np.ndarray:
    T = np.eye(4)
    if prismatic:
        T[:3, 3] = axis * value
    else:
        K = np.array([[0.0, -axis[2], axis[1]], [axis[2], 0.0, -axis[0]], [-axis[1], axis[0], 0.0]])
        T[:3, :3] = np.eye(3) + np.sin(value) * K + (1.0 - np.cos(value)) * (K @ K)
    return T


def restrict_to_joints(model: RobotModel, keep: tuple[str, ...], fixed: dict[str, float]) -> RobotModel:
    """The model with only ``keep`` actuated; every other actuated joint frozen at ``fixed[name]`` (default 0
    clipped into its limits) and folded into its link's fixed origin."""
    unknown = [n for n in keep if n not in model.joint_names]
    if unknown:
        raise RobotModelError(f"robot {model.name!r} has no actuated joints {unknown}")
    keep_idx = [model.joint_names.index(n) for n in model.joint_names if n in keep]
    new_index = {old: k for k, old in enumerate(keep_idx)}
    parent_T_link = model.parent_T_link.copy()
    link_joint = model.link_joint.copy()
    joint_axis = model.joint_axis.copy()
    prismatic = model.joint_prismatic.copy()
    frozen: dict[str, float] = {}
    for i in range(len(model.link_names)):
        j = int(model.link_joint[i])
        if j < 0:
            continue
        if j in new_index:
            link_joint[i] = new_index[j]
            continue
        name = model.joint_names[j]
        value = float(np.clip(fixed.get(name, 0.0), model.lower[j], model.upper[j]))
        frozen[name] = value
        parent_T_link[i] = model.parent_T_link[i] @ _joint_transform(model.joint_axis[i], value, bool(prismatic[i]))
        link_joint[i] = -1
        joint_axis[i] = 0.0
        prismatic[i] = False
    sel = np.array(keep_idx, dtype=np.int64)
    return dataclasses.replace(
        model,
        joint_names=tuple(model.joint_names[k] for k in keep_idx),
        lower=model.lower[sel],
        upper=model.upper[sel],
        velocity_limit=model.velocity_limit[sel],
        acceleration_limit=model.acceleration_limit[sel],
        parent_T_link=parent_T_link,
        link_joint=link_joint,
        joint_axis=joint_axis,
        joint_prismatic=prismatic,
        fixed_joint_names=model.fixed_joint_names + tuple(frozen),
        frozen_positions={**model.frozen_positions, **frozen},
    )


def default_group(srdf: Srdf) -> str:
    """The planning group: the parent group of the first end effector, else the first chain group."""
    for ee in srdf.end_effectors:
        if ee.parent_group in srdf.groups:
            return ee.parent_group
    for ee in srdf.end_effectors:
        for name, spec in srdf.groups.items():
            if any(tip == ee.parent_link for _, tip in spec.chains):
                return name
    for name, spec in srdf.groups.items():
        if spec.chains:
            return name
    if not srdf.groups:
        raise RobotModelError(f"SRDF {srdf.path}: defines no <group>")
    return next(iter(srdf.groups))


def load_robot_srdf(
    urdf: str | Path,
    srdf: str | Path,
    *,
    group: str | None = None,
    package_dirs: tuple[Path, ...] | None = None,
    fixed_positions: dict[str, float] | None = None,
) -> tuple[RobotModel, Srdf]:
    """Load ``urdf`` with ``srdf``: the joint vector of ``group`` (default: :func:`default_group`), the other
    actuated joints frozen (``fixed_positions``, else the SRDF's first named state of their group, else 0),
    the SRDF's disabled collision pairs, and ``tip_link`` = the end effector's parent link (``tool0`` when the
    URDF has one below it). ``package://`` mesh URIs resolve against ``package_dirs`` (default: the URDF's
    folder).
    """
    urdf = Path(urdf)
    dirs = (urdf.parent,) if package_dirs is None else tuple(Path(p) for p in package_dirs)
    full = load_robot(urdf, package_dirs=dirs)
    info = parse_srdf(srdf)
    for pair in info.disabled_pairs:
        for link in pair:
            if link not in full.link_names:
                raise RobotModelError(f"SRDF {info.path}: disable_collisions link {link!r} is not a link of {urdf}")
    name = group or default_group(info)
    links = group_joint_links(info, full, name)
    keep = tuple(full.joint_names[full.link_joint[i]] for i in sorted(links) if full.link_joint[i] >= 0)
    if not keep:
        raise RobotModelError(f"SRDF {info.path}: group {name!r} has no actuated joint of {urdf}")
    fixed: dict[str, float] = {}
    for states in info.group_states.values():
        for values in list(states.values())[:1]:
            fixed.update({j: v for j, v in values.items() if j not in keep})
    fixed.update(fixed_positions or {})
    model = restrict_to_joints(full, keep, fixed)
    tip = _tip_link(info, model, name)
    return (
        dataclasses.replace(model, disabled_pairs=model.disabled_pairs | info.disabled_pairs, tip_link=tip, group=name),
        info,
    )


def _tip_link(info: Srdf, model: RobotModel, group: str) -> str:
    tip = None
    for ee in info.end_effectors:
        if ee.parent_group in ("", group) and ee.parent_link in model.link_names:
            tip = ee.parent_link
            break
    if tip is None:
        chains = info.groups[group].chains
        tip = chains[-1][1] if chains else model.link_names[-1]
    if "tool0" in model.link_names:
        i = model.link_index("tool0")
        t = model.link_index(tip)
        # tool0 rigidly attached to the tip (same moving ancestor) is the TCP the UR solvers know.
        if _moving_ancestor(model, i) == _moving_ancestor(model, t):
            return "tool0"
    return tip


def _moving_ancestor(model: RobotModel, i: int) -> int:
    while i >= 0 and model.link_joint[i] < 0:
        i = int(model.link_parent[i])
    return i
