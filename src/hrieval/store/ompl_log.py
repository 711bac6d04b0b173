"""OMPL benchmark log files from a result database, for ``ompl_benchmark_statistics.py`` and Planner Arena.

One log per (experiment, query) — OMPL's and MoveIt's notion of an experiment is one motion planning
problem — named ``<campaign>_<experiment>_<query>.log``. The format follows OMPL's grammar
(``doc/markdown/benchmark.md``) and what its parser, ``ompl/_benchmark_statistics.py``, really does (read and
run on test logs; docs/campaigns.md, "Exports"):

- booleans are written ``0`` / ``1`` (``true`` would be stored as text and averaged as 0);
- an undefined value (the length of a run without a path) is an empty field, which the parser stores as
  NULL; every run line ends in ``"; "`` (the parser drops the last element);
- the counts (experiment properties, run properties, runs) are exact;
- names carry no spaces where the parser keeps only the last token (experiment name, host name).

Experiment properties: ``scene_type`` (static), ``person_posture`` (E1..E3), the query, the campaign,
``hrieval_experiment`` (E1..E3; not ``experiment``, the column Planner Arena makes from the log's name), the
robot and the person's placement. Run properties mirror OMPL's (``time`` is the planner's solve time ppt,
``simplification time`` st — Planner Arena adds the two), plus the rest of T (``interpolation time`` it,
``process time`` pt, ``total time`` T, as MoveIt names it) and the path metrics. ``solution clearance`` is
the exact distance (meshes, every shape); ``solution clearance person`` / ``static`` the exact distance to the
person / the static scene alone, ``solution clearance bound`` the planner's sphere-model bound.
"""

from __future__ import annotations

import json
import math
import re
from collections import defaultdict
from pathlib import Path
from typing import Any

from hrieval.errors import StoreError
from hrieval.store.db import CampaignInfo, ExperimentInfo, ResultStore

STATUS_ENUM = (
    "status|Unknown status|Invalid start|Invalid goal|Unrecognized goal type|Timeout|Approximate solution|"
    "Exact solution|Crash|Unknown status|Unknown status"
)

#: (property name in the log, SQL type, how to get it from a run row)
RUN_PROPERTIES: tuple[tuple[str, str, Any], ...] = (
    ("approximate solution", "BOOLEAN", lambda r: int(r["status"] == 5)),
    ("correct solution", "BOOLEAN", lambda r: int(bool(r["correct"]))),
    ("interpolation time", "REAL", lambda r: r["time_interpolate"]),
    ("process time", "REAL", lambda r: r["time_process"]),
    ("run index", "INTEGER", lambda r: r["run_index"]),
    ("seed", "INTEGER", lambda r: r["seed"]),
    ("simplification time", "REAL", lambda r: r["time_simplify"]),
    ("solution clearance", "REAL", lambda r: r["clearance_mean"]),
    ("solution clearance bound", "REAL", lambda r: r["clearance_parts"].get("clearance_bound")),
    ("solution clearance bound min", "REAL", lambda r: r["clearance_parts"].get("clearance_bound_min")),
    ("solution clearance min", "REAL", lambda r: r["clearance_min"]),
    ("solution clearance person", "REAL", lambda r: r["clearance_parts"].get("clearance_person")),
    ("solution clearance person min", "REAL", lambda r: r["clearance_parts"].get("clearance_person_min")),
    ("solution clearance static", "REAL", lambda r: r["clearance_parts"].get("clearance_static")),
    ("solution clearance static min", "REAL", lambda r: r["clearance_parts"].get("clearance_static_min")),
    ("solution length", "REAL", lambda r: r["length"]),
    ("solution segments", "INTEGER", lambda r: r["waypoints"] - 1 if r["waypoints"] else None),
    ("solution smoothness", "REAL", lambda r: r["smoothness"]),
    ("solution tcp length", "REAL", lambda r: r["tcp_length"]),
    ("solved", "BOOLEAN", lambda r: int(bool(r["solved"]))),
    ("status", "ENUM", lambda r: r["status"]),
    ("time", "REAL", lambda r: r["time_plan"]),
    ("total time", "REAL", lambda r: r["time_total"]),
)


def _token(text: str) -> str:
    """A name the parser keeps whole: no whitespace, no ';' or '|'."""
    return re.sub(r"[\s;|=]+", "_", str(text)).strip("_") or "unnamed"


def _value(v: Any) -> str:
    """A run-line field: empty for undefined (NULL), integers as integers, floats in full precision."""
    if v is None:
        return ""
    if isinstance(v, bool):
        return str(int(v))
    if isinstance(v, int):
        return str(v)
    x = float(v)
    if not math.isfinite(x):
        return ""
    return repr(x)


def _setting(v: Any) -> str:
    if isinstance(v, list | tuple):
        return ",".join(_setting(x) for x in v)
    if isinstance(v, bool):
        return str(int(v))
    return str(v).replace("\n", " ")


def _prop_value(v: Any) -> str:
    return str(v).replace("\n", " ").replace(" = ", "=")


def write_ompl_logs(store: ResultStore, out_dir: str | Path, *, campaign: int | str | None = None) -> list[Path]:
    """Write one OMPL benchmark log per (experiment, query) of a campaign into ``out_dir``; the paths."""
    out = Path(out_dir)
    try:
        out.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise StoreError(f"cannot create the export folder {out}: {exc}") from exc
    info = store.campaign(campaign)
    planners = {pid: settings for pid, (_, settings) in store.planner_settings().items()}
    ompl_version = _ompl_version()
    experiments = {e.name: e for e in store.experiments(info.id)}
    by_problem: dict[tuple[str, str], list[dict[str, Any]]] = defaultdict(list)
    for row in store.run_rows(info.id):
        if experiments[row["experiment"]].scene_type == "dynamic":
            continue  # a live run's plans: each another problem (hrieval.store.export says so for a campaign)
        by_problem[(row["experiment"], row["query"])].append(row)
    sessions = store.sessions(info.id)
    paths: list[Path] = []
    for (exp_name, query), rows in by_problem.items():
        exp = experiments[exp_name]
        name = f"{_token(info.name)}_{_token(exp_name)}_{_token(query)}"
        path = out / f"{name}.log"
        text = _log_text(name, info, exp, query, rows, planners, sessions, ompl_version)
        try:
            path.write_text(text, encoding="utf-8")
        except OSError as exc:
            raise StoreError(f"cannot write {path}: {exc}") from exc
        paths.append(path)
    return paths


def _ompl_version() -> str:
    from importlib import metadata

    try:
        return metadata.version("ompl")
    except metadata.PackageNotFoundError:
        return "0.0.0"


def _log_text(
    name: str,
    info: CampaignInfo,
    exp: ExperimentInfo,
    query: str,
    rows: list[dict[str, Any]],
    planners: dict[int, dict[str, Any]],
    sessions: list[dict[str, Any]],
    ompl_version: str,
) -> str:
    """The whole log: experiment properties, the machine and set-up, then one block per planner."""
    props = _experiment_properties(info, exp, query)
    session = _session_for(rows, sessions)
    machine, versions, git = _provenance(session)
    hostname = _token(machine.get("hostname") or (rows[0]["worker"].split(":")[0] if rows else "unknown"))
    by_planner: dict[str, list[dict[str, Any]]] = defaultdict(list)
    for r in rows:
        by_planner[r["planner"]].append(r)
    runs_per_planner = max(len(v) for v in by_planner.values())
    total_time = sum(r["wall_s"] for r in rows)

    lines = [f"OMPL version {ompl_version}", f"Experiment {name}", f"{len(props)} experiment properties"]
    lines += [f"{pname} {ptype} = {_prop_value(v)}" for pname, ptype, v in props]
    lines += [f"Running on {hostname}", f"Starting at {_start_date(rows)}"]
    lines += ["<<<|", *_setup_lines(info, exp, query, versions, git), "|>>>"]
    lines += ["<<<|", *_cpu_lines(machine, session), "|>>>"]
    lines += [
        f"{info.seed} is the random seed",
        f"{exp.time_limit!r} seconds per run",
        "-1 MB per run",
        f"{runs_per_planner} runs per planner",
        f"{total_time!r} seconds spent to collect the data",
        "1 enum type",
        STATUS_ENUM,
        f"{len(by_planner)} planners",
    ]
    for label, prow in by_planner.items():
        lines += _planner_block(label, prow, planners.get(prow[0]["planner_config_id"], {}))
    return "\n".join(lines) + "\n"


def _experiment_properties(info: CampaignInfo, exp: ExperimentInfo, query: str) -> list[tuple[str, str, Any]]:
    """(name, SQL type, value) of the experiment's properties, the undefined ones left out."""
    person = exp.scene.get("person") or {}  # None: a scene without a person
    props: list[tuple[str, str, Any]] = [
        ("scene_type", "TEXT", exp.scene_type),
        ("person_posture", "TEXT", exp.posture),
        ("query", "TEXT", query),
        ("campaign", "TEXT", info.name),
        # Not "experiment": Planner Arena renames the log's experiment name (column ``name``) to that.
        ("hrieval_experiment", "TEXT", exp.name),
        ("robot", "TEXT", Path(exp.robot).name),
        ("person_x", "REAL", person.get("x")),
        ("person_y", "REAL", person.get("y")),
        ("person_yaw", "REAL", person.get("yaw")),
    ]
    return [p for p in props if p[2] is not None]


def _provenance(session: dict[str, Any] | None) -> tuple[dict[str, Any], dict[str, Any], dict[str, Any]]:
    """The machine, versions and git entries of a session's provenance (empty without a session)."""
    if not session:
        return {}, {}, {}
    provenance = session.get("provenance", {})
    return provenance.get("machine", {}), provenance.get("versions", {}), provenance.get("git") or {}


def _start_date(rows: list[dict[str, Any]]) -> str:
    """The earliest start of these runs, ISO 8601 in UTC with microseconds ("unknown" for 0)."""
    from datetime import UTC, datetime

    started = min(r["started_at"] for r in rows)
    return datetime.fromtimestamp(started, UTC).isoformat(timespec="microseconds") if started else "unknown"


def _setup_lines(
    info: CampaignInfo, exp: ExperimentInfo, query: str, versions: dict[str, Any], git: dict[str, Any]
) -> list[str]:
    """The set-up block: versions, commit, robot, scene and query."""
    query_info: dict[str, Any] = next((q for q in exp.queries if q.get("name") == query), {})
    return [
        f"hrieval {versions.get('hrieval', '?')} campaign {info.name} (config {info.config_hash}), "
        f"experiment {exp.name}, query {query}",
        f"git commit {git.get('commit', '?')}{' (dirty)' if git.get('dirty') else ''}",
        f"robot {exp.robot}; scene {json.dumps(exp.scene, sort_keys=True)}",
        f"query {json.dumps(query_info, sort_keys=True)}",
    ]


def _cpu_lines(machine: dict[str, Any], session: dict[str, Any] | None) -> list[str]:
    """The machine block: CPU, memory, platform and the executor."""
    executor = session or {}
    return [
        f"{machine.get('cpu', 'unknown CPU')}",
        f"{machine.get('cpu_count', '?')} CPUs, {machine.get('memory_bytes') or '?'} bytes of memory, "
        f"{machine.get('platform', '')}",
        f"executor {executor.get('executor', '?')} with {executor.get('workers', '?')} worker(s)",
    ]


def _planner_block(label: str, rows: list[dict[str, Any]], settings: dict[str, Any]) -> list[str]:
    """One planner's block: its settings, the run properties, one line per run in run order, ``.``."""
    common = {k: v for k, v in sorted(settings.items()) if k not in ("planner", "label")}
    lines = [f"geometric_{_token(label)}", f"{len(common)} common properties"]
    lines += [f"{k} = {_setting(v)}" for k, v in common.items()]
    lines.append(f"{len(RUN_PROPERTIES)} properties for each run")
    lines += [f"{pname} {ptype}" for pname, ptype, _ in RUN_PROPERTIES]
    lines.append(f"{len(rows)} runs")
    for r in sorted(rows, key=lambda r: r["run_index"]):
        lines.append("".join(f"{_value(get(r))}; " for _, _, get in RUN_PROPERTIES))
    lines.append(".")
    return lines


def _session_for(rows: list[dict[str, Any]], sessions: list[dict[str, Any]]) -> dict[str, Any] | None:
    """The session that recorded most of these runs."""
    if not sessions:
        return None
    counts: dict[int, int] = defaultdict(int)
    for r in rows:
        if r.get("session_id") is not None:
            counts[r["session_id"]] += 1
    by_id = {s["id"]: s for s in sessions}
    if counts:
        best = max(counts, key=lambda k: counts[k])
        if best in by_id:
            return by_id[best]
    return sessions[-1]
