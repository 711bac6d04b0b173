"""Parameter sweeps in a scenario file: a planner parameter given as several values becomes several configs.

In ``planners:`` any numeric parameter (``range``, ``goal_bias``, ``border_fraction``,
``max_nearest_neighbors``, ...) may be given as

- a list: ``range: [0.05, 0.1, 0.2]``;
- ``{values: [0.05, 0.1, 0.2]}`` (the same);
- ``{log: [a, b], n: k}``: k values spaced evenly in log10 from a to b (a, b > 0), ends included;
- ``{linear: [a, b], n: k}``: k values spaced evenly from a to b, ends included.

Integer parameters stay integers (log/linear values are rounded and duplicates dropped). Several swept
parameters of one entry give their Cartesian product. Each value set becomes its own planner entry labelled
``<label>[<param>=<value>,...]`` (e.g. ``RRTConnect[range=0.1]``), so it is stored, resumed and exported
(one OMPL log planner block per config, parameters listed) like any planner; values in labels are printed
with up to 6 significant digits (``%g``).
"""

from __future__ import annotations

import dataclasses
import itertools
import math
from collections.abc import Mapping, Sequence
from typing import Any

import numpy as np

from hrieval.errors import CampaignError, HrievalError

SPEC_KEYS = ("values", "log", "linear", "n")


def _numeric_fields(planner: str) -> dict[str, type]:
    """Parameter name -> int or float, for the planner's numeric (non-bool, scalar) parameters."""
    from hrieval.planning.configs import CONFIGS, resolve_planner

    try:
        cls = CONFIGS[resolve_planner(planner)]
    except HrievalError:
        return {}  # the planner parsing reports an unknown planner with the list of valid ones
    out: dict[str, type] = {}
    for f in dataclasses.fields(cls):
        d = f.default
        if isinstance(d, bool) or not isinstance(d, int | float):
            continue
        out[f.name] = int if isinstance(d, int) else float
    return out


def _ompl_name(planner: str) -> str:
    from hrieval.planning.configs import resolve_planner

    return resolve_planner(planner)


def sweep_values(spec: Any, *, kind: type, where: str) -> list[float] | list[int] | None:
    """The values of a swept parameter, or None when ``spec`` is a single value (no sweep)."""
    if isinstance(spec, list | tuple):
        values = list(spec)
    elif isinstance(spec, Mapping):
        values = _mapping_values(spec, kind=kind, where=where)
    else:
        return None
    return _checked_values(values, kind=kind, where=where)


def _mapping_values(spec: Mapping, *, kind: type, where: str) -> list:
    """The values a ``{values: ...}``, ``{log: ...}`` or ``{linear: ...}`` sweep names, not checked yet."""
    bad = sorted(set(spec) - set(SPEC_KEYS))
    modes = [k for k in ("values", "log", "linear") if k in spec]
    if bad or len(modes) != 1:
        raise CampaignError(
            f"{where}: a sweep is a list of values, {{values: [...]}}, {{log: [a, b], n: k}} or "
            f"{{linear: [a, b], n: k}}; got keys {sorted(spec)}"
        )
    mode = modes[0]
    if mode == "values":
        values = spec["values"]
        if not isinstance(values, list | tuple):
            raise CampaignError(f"{where}.values: expected a list of numbers; got {values!r}")
        return list(values)
    return _spaced_values(spec, mode, kind=kind, where=where)


def _spaced_values(spec: Mapping, mode: str, *, kind: type, where: str) -> list:
    """The ``n`` values of a ``{log: [a, b], n: k}`` or ``{linear: [a, b], n: k}`` sweep (rounded for an integer)."""
    ends, n = spec[mode], spec.get("n")
    if (
        not isinstance(ends, list | tuple)
        or len(ends) != 2
        or not all(_is_number(x) for x in ends)
        or not isinstance(n, int)
        or isinstance(n, bool)
        or n < 2
    ):
        raise CampaignError(
            f"{where}: {{{mode}: [a, b], n: k}} needs two numbers a, b and an integer k >= 2; got {dict(spec)}"
        )
    a, b = float(ends[0]), float(ends[1])
    if mode == "log":
        if a <= 0 or b <= 0:
            raise CampaignError(f"{where}: a log sweep needs a, b > 0; got [{a}, {b}]")
        spaced = np.logspace(math.log10(a), math.log10(b), n)
    else:
        spaced = np.linspace(a, b, n)
    values = [float(v) for v in spaced]
    return [int(round(v)) for v in values] if kind is int else values


def _checked_values(values: list, *, kind: type, where: str) -> list[float] | list[int]:
    """A sweep's values checked (numbers, integers for an integer parameter), typed and without duplicates."""
    if not values:
        raise CampaignError(f"{where}: a sweep needs at least one value; got an empty list")
    if not all(_is_number(v) for v in values):
        raise CampaignError(f"{where}: a sweep's values must be numbers; got {values!r}")
    if kind is int:
        if not all(float(v).is_integer() for v in values):
            raise CampaignError(f"{where}: this parameter is an integer; got {values!r}")
        values = [int(v) for v in values]
    else:
        values = [float(v) for v in values]
    return list(dict.fromkeys(values))


def _is_number(x: Any) -> bool:
    return isinstance(x, int | float) and not isinstance(x, bool) and math.isfinite(x)


def value_text(v: float | int) -> str:
    """A parameter value as it appears in a config label (%g, 6 significant digits)."""
    return str(v) if isinstance(v, int) else f"{v:g}"


def expand_sweeps(items: Sequence[Any], file: str) -> list[tuple[str, Any]]:
    """The scenario's ``planners`` list with sweeps expanded: (where, item) per planner config.

    ``where`` is the entry's position in the file (``planners[2]``), so errors still point at the line the user
    wrote; an expanded item carries its generated ``label``.
    """
    out: list[tuple[str, Any]] = []
    for i, item in enumerate(items):
        where = f"planners[{i}]"
        if not isinstance(item, Mapping) or not isinstance(item.get("planner"), str):
            out.append((where, item))
            continue
        fields = _numeric_fields(item["planner"])
        swept: dict[str, list] = {}
        for key, spec in item.items():
            if key in fields:
                values = sweep_values(spec, kind=fields[key], where=f"{file}: {where}.{key}")
                if values is not None:
                    swept[key] = values
        if not swept:
            out.append((where, item))
            continue
        base = item.get("label") or _ompl_name(item["planner"])
        if not isinstance(base, str) or not base.strip():
            out.append((where, item))  # the planner parsing reports the bad label
            continue
        names = list(swept)
        for combo in itertools.product(*(swept[k] for k in names)):
            params = dict(zip(names, combo, strict=True))
            label = f"{base.strip()}[{','.join(f'{k}={value_text(v)}' for k, v in params.items())}]"
            out.append((where, {**item, **params, "label": label}))
    return out
