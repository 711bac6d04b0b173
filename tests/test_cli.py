"""The command line surface: arguments checked before anything heavy, a table with units, help on every option."""

from __future__ import annotations

import argparse
import json
import subprocess
import sys
from pathlib import Path
from types import SimpleNamespace

import pytest

from hrieval import cli

BAD_PLAN_ARGS = {
    "planner": (["-e", "E2", "-p", "Foo"], "valid planners: "),
    "experiment": (["-e", "E9"], "valid experiments: E1, E2, E3"),
    "manoeuvre": (["-m", "M7"], "valid manoeuvres: M1, M2"),
    "runs": (["-n", "0"], "at least 1"),
    "time limit": (["--time-limit", "-1"], "positive number of seconds"),
    "robot": (["--robot", "kuka"], "known robot name"),
    "not an int": (["-n", "many"], "invalid int value: 'many'"),
    "unknown option": (["--speed", "3"], "unrecognized arguments: --speed 3"),
}

_REJECT_SCRIPT = """
import contextlib, io, json, sys
from hrieval.cli import main
out = {}
for name, argv in json.loads(sys.argv[1]).items():
    o, e = io.StringIO(), io.StringIO()
    with contextlib.redirect_stdout(o), contextlib.redirect_stderr(e):
        try:
            rc = main(["plan", *argv])
        except SystemExit as exc:
            rc = exc.code
    out[name] = [rc, o.getvalue(), e.getvalue()]
heavy = ("hrieval.planning.backend", "hrieval.collision.checker", "ompl", "numba", "yourdfpy", "scipy.stats")
out["_heavy"] = sorted(m for m in heavy if m in sys.modules)
print(json.dumps(out))
"""


def test_bad_plan_arguments_are_one_line_exit_2_before_the_header_and_before_heavy_imports():
    argvs = {k: v[0] for k, v in BAD_PLAN_ARGS.items()}
    p = subprocess.run(
        [sys.executable, "-c", _REJECT_SCRIPT, json.dumps(argvs)], capture_output=True, text=True, timeout=120
    )
    assert p.returncode == 0, p.stderr
    out = json.loads(p.stdout)
    assert out.pop("_heavy") == []  # nothing of planning, collision, OMPL, numba, the URDF parser or SciPy stats
    for name, (rc, stdout, stderr) in out.items():
        assert rc == 2, name
        assert stdout == "", f"{name}: printed before rejecting: {stdout!r}"
        assert stderr.count("\n") == 1 and stderr.startswith("hrieval"), f"{name}: {stderr!r}"
        assert BAD_PLAN_ARGS[name][1] in stderr, f"{name}: {stderr!r}"


BAD_LIVE_ARGS = {
    "planner": (["-p", "Foo"], "valid planners: "),
    "experiment": (["-e", "E9"], "valid experiments: E1, E2, E3"),
    "iterations": (["--iterations", "0"], "at least 1 plan"),
}


def test_bad_live_arguments_are_refused_before_the_live_stack_loads():
    script = _REJECT_SCRIPT.replace('main(["plan", *argv])', 'main(["live", *argv])')
    argvs = {k: v[0] for k, v in BAD_LIVE_ARGS.items()}
    p = subprocess.run([sys.executable, "-c", script, json.dumps(argvs)], capture_output=True, text=True, timeout=120)
    assert p.returncode == 0, p.stderr
    out = json.loads(p.stdout)
    assert out.pop("_heavy") == []
    for name, (rc, stdout, stderr) in out.items():
        assert (rc, stdout, stderr.count("\n")) == (2, "", 1), f"{name}: {rc} {stdout!r} {stderr!r}"
        assert BAD_LIVE_ARGS[name][1] in stderr, f"{name}: {stderr!r}"


def _rec(query: str, run: int, status: str, *, total_s: float, length: float | None):
    metrics = None
    if length is not None:
        metrics = SimpleNamespace(
            length=length,
            smoothness=0.1,
            clearance_mean=0.05,
            clearance_min=0.01,
            tcp_length_m=0.8,
            correct=True,
        )
    times = SimpleNamespace(total=total_s, plan=total_s / 2, interpolate=0.0, simplify=total_s / 2, process=0.0)
    result = SimpleNamespace(
        status=SimpleNamespace(name=status), solved=status == "EXACT", times=times, metrics=metrics, reason=""
    )
    row = None
    if metrics is not None:
        row = {
            "length": length,
            "smoothness": 0.1,
            "clearance_mean": 0.05,
            "clearance_min": 0.01,
            "clearance_person_min": 0.2,
            "clearance_bound_min": 0.005,
            "tcp_length_m": 0.8,
        }
    return SimpleNamespace(query=f"E1/{query}", run=run, result=result, metrics_row=lambda: row)


def test_table_columns_have_units_and_the_summary_is_the_median_of_solved_runs():
    cols = cli.plan_columns(smoothness="moveit")
    units = {c.label: c.unit for c in cols}
    assert units == {
        "T": "ms",
        "ppt": "ms",
        "it": "ms",
        "st": "ms",
        "pt": "ms",
        "length": "rad",
        "smooth": "rad^2",
        "clr mean": "m",
        "clr min": "m",
        "person": "m",
        "bound": "m",
        "tcp": "m",
    }
    assert {c.label: c.unit for c in cli.plan_columns(smoothness="ompl")}["smooth"] == "1/rad^2"
    recs = [
        _rec("M1", 0, "EXACT", total_s=0.010, length=4.0),
        _rec("M1", 1, "EXACT", total_s=0.030, length=5.0),
        _rec("M1", 2, "EXACT", total_s=0.020, length=7.0),
        _rec("M1", 3, "TIMEOUT", total_s=5.0, length=None),  # not in the medians
    ]
    header, unit_line = cli.plan_header(cols).splitlines()
    assert header.split()[:4] == ["query", "run", "status", "T"]
    assert unit_line.split() == [c.unit for c in cols]
    # every label and its unit end in the same column
    for c in cols:
        end = header.index(f" {c.label} " if c.label != "tcp" else " tcp") + len(c.label) + 1
        assert unit_line[:end].rstrip().endswith(c.unit)
    timeout_row = cli.plan_row(recs[3], cols)
    assert "TIMEOUT" in timeout_row and timeout_row.split()[3] == "5000.00" and timeout_row.split()[-1] == "-"
    summary = cli.plan_summary(recs, cols).split()
    assert summary[:3] == ["median", "3/4", "solved"]
    assert summary[3] == "20.00"  # T median of 10, 30, 20 ms (the 5 s timeout left out)
    assert summary[3 + 5] == "5.000"  # length median


def test_plan_prints_a_row_per_run_and_imports_no_statistics_or_plotting():
    code = (
        "import sys\n"
        "from hrieval.cli import main\n"
        "rc = main(['plan', '-e', 'E1', '-p', 'RRTConnect', '-n', '2', '-m', 'M1'])\n"
        "print('LOADED', sorted(m for m in ('scipy.stats', 'matplotlib') if m in sys.modules), rc)\n"
    )
    p = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=300)
    assert p.returncode == 0, p.stderr
    lines = p.stdout.splitlines()
    assert lines[-1] == "LOADED [] 0"
    assert lines[1].split()[:4] == ["query", "run", "status", "T"]
    assert lines[2].split()[:5] == ["ms"] * 5
    rows = [line for line in lines if line.startswith("M1")]
    assert len(rows) == 2 and all(" EXACT " in r for r in rows)
    summary = lines[-2].split()
    assert summary[:3] == ["median", "2/2", "solved"]
    t = sorted(float(r.split()[3]) for r in rows)
    assert float(summary[3]) == pytest.approx(sum(t) / 2, abs=0.006)


def _commands() -> dict[str, argparse.ArgumentParser]:
    parser = cli.build_parser()
    (sub,) = (a for a in parser._actions if isinstance(a, argparse._SubParsersAction))
    return dict(sub.choices)


def test_every_option_has_help_and_shows_its_default():
    commands = _commands()
    assert {"plan", "bench", "report", "migrate", "export", "sense", "live", "dynamic", "serve"} <= set(commands)
    for name, sub in commands.items():
        text = sub.format_help()
        for action in sub._actions:
            if isinstance(action, argparse._HelpAction):
                continue
            assert action.help, f"{name} {action.dest}: no help text"
            if action.default not in (None, False):
                assert f"(default: {action.default})" in " ".join(text.split()), f"{name} {action.dest}"


def test_top_level_help_is_plain_text_and_lists_the_commands():
    text = cli.build_parser().format_help()
    assert "``" not in text and "hrieval: evaluate robot motion planners" in text
    for name in _commands():
        assert f"    {name} " in text


def test_bench_help_names_the_built_in_scenarios_and_where_to_copy_one_from():
    text = _commands()["bench"].format_help()
    assert "built-in scenarios: example_joint_goals, paper_moveit, paper_static." in text
    copy = next(line for line in text.splitlines() if line.strip().startswith("cp "))
    src = Path(copy.split()[1])
    assert src.is_file() and src.name == "paper_static.yaml"


def test_serve_host_help_says_how_to_pass_the_token():
    text = " ".join(_commands()["serve"].format_help().split())
    assert "?token=" in text and "$HRIEVAL_TOKEN" in text


def test_interrupted_starts_on_its_own_line_after_a_progress_bar(monkeypatch, capsys):
    import hrieval.campaign.runner

    def interrupted_campaign(*args, progress, **kw):  # the campaign is stopped after 3 of its 10 runs
        progress(SimpleNamespace(total=10, done=3, failures=0, skipped=0, stage="runs"))
        raise KeyboardInterrupt

    monkeypatch.setattr(hrieval.campaign.runner, "run_campaign", interrupted_campaign)
    assert cli.main(["bench", "--quick"]) == 130
    err = capsys.readouterr().err
    assert "3/10" in err
    assert "\nhrieval: interrupted\n" in err


def test_bench_preloads_the_report_modules_and_waits_for_them_before_the_first_run(monkeypatch, capsys):
    """The report's imports (scipy.stats, matplotlib and its font list: seconds on a fresh install) happen while
    the workers warm up, in a thread that has finished before the first timed run starts."""
    import time

    import hrieval.campaign.runner
    import hrieval.report

    events = []

    def slow_preload(*, figures):
        time.sleep(0.5)
        events.append(("preloaded", figures))

    def campaign(*args, progress, **kw):
        progress(SimpleNamespace(total=10, done=0, failures=0, skipped=0, stage="runs"))
        events.append(("first run", None))
        raise KeyboardInterrupt

    monkeypatch.setattr(hrieval.report, "preload", slow_preload)
    monkeypatch.setattr(hrieval.campaign.runner, "run_campaign", campaign)
    assert cli.main(["bench", "--quick", "--no-progress", "--no-report"]) == 130
    assert events == [("preloaded", False), ("first run", None)]
