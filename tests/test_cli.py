"""The `snake` command as a user types it: output, --json, and one-line errors with exit code 2."""

from __future__ import annotations

import argparse
import json
import shutil
import subprocess
import sys

import pytest

from conftest import REPO, run_snake


def test_help_lists_the_commands():
    out = run_snake("--help")
    assert out.returncode == 0
    for command in ("actions", "simulate"):
        assert command in out.stdout


def test_actions_json_lists_all_35():
    out = run_snake("actions", "--json")
    assert out.returncode == 0, out.stderr
    payload = json.loads(out.stdout)
    assert [a["id"] for a in payload["actions"]] == list(range(35))
    assert payload["actions"][0]["name"] == "relax"


def test_actions_table():
    out = run_snake("actions")
    assert out.returncode == 0 and len(out.stdout.strip().splitlines()) == 35


def test_simulate_json_reports_metrics_and_positions():
    out = run_snake("simulate", "--terrain", "rubble", "--seed", "4", "--actions", "15,16,17,18,15,16,17,18", "--json")
    assert out.returncode == 0, out.stderr
    result = json.loads(out.stdout)           # stdout is exactly one JSON object (PyBullet's banners kept off it)
    assert set(result) >= {"y_min", "c_pairwise", "reward", "body_positions", "sim_time_s", "wall_time_s"}
    assert len(result["body_positions"]) == 10 and len(result["steps"]) == 8
    assert result["sim_time_s"] == pytest.approx(4.0)
    assert result["y_min"] > 0.0


def test_simulate_text_output():
    out = run_snake("simulate", "--actions", "0,1")
    assert out.returncode == 0 and "y_min" in out.stdout and "body_9" in out.stdout


@pytest.mark.reliability("CLI arguments", "one-line error on stderr, exit code 2, nothing on stdout")
@pytest.mark.parametrize("args, fragment", [
    (["simulate", "--actions", "3,99"], "unknown action id"),
    (["simulate", "--actions", "3,x"], "comma-separated integers"),
    (["simulate", "--actions", "-1"], "unknown action id"),
    (["simulate", "--terrain", "moon", "--actions", "1"], "unknown terrain"),
    (["simulate", "--seed", "-4", "--actions", "1"], "non-negative integer"),
    (["simulate", "--seed", "99999999999", "--actions", "1"], "seed must be"),
    (["simulate"], "--actions"),
    (["nonsense"], "invalid choice"),
])
def test_bad_arguments_are_a_one_line_error_with_exit_code_2(args, fragment):
    out = run_snake(*args)
    assert out.returncode == 2
    lines = [l for l in out.stderr.strip().splitlines() if not l.startswith("pybullet build time")]
    assert len(lines) == 1 and fragment in lines[0], out.stderr
    assert out.stdout == ""


def test_generated_docs_match_the_config():
    out = subprocess.run([sys.executable, "-m", "tools.docs", "--check"], cwd=REPO, capture_output=True, text=True,
                         timeout=300)
    assert out.returncode == 0, out.stderr


@pytest.fixture
def readme_results():
    from tools import readme_results
    return readme_results


def test_readme_results_table_is_what_the_bench_data_gives(readme_results):
    for doc in readme_results.DOCS:
        text = (readme_results.REPO / doc).read_text()
        assert readme_results.difference(text, readme_results.rebuilt(text, doc)) is None, doc


def test_a_retyped_number_fails_the_check_and_the_command_rewrites_it(readme_results, tmp_path, monkeypatch):
    from tools import docs as docs_commands

    doc = "docs/performance.md"              # the table with the physics row
    text = (readme_results.REPO / doc).read_text()
    table = text.split("<!-- results:begin -->")[1].split("<!-- results:end -->")[0]
    cell = next(line for line in table.splitlines() if "steps/s" in line)
    retyped = text.replace(cell, cell.replace("steps/s", "steps/s (retyped 9,999)"))
    assert "retyped 9,999" in readme_results.difference(retyped, readme_results.rebuilt(retyped, doc))
    assert readme_results.rebuilt(retyped, doc) == text
    repo = tmp_path / "repo"          # `--check` names the row, `make docs` rewrites it
    (repo / "docs").mkdir(parents=True)
    for relative in docs_commands.GENERATED:
        (repo / relative).write_text((readme_results.REPO / relative).read_text())
    (repo / doc).write_text(retyped)
    monkeypatch.setattr(docs_commands, "REPO", repo)
    with pytest.raises(docs_commands.DocsError, match=f"{doc} .*retyped 9,999"):
        docs_commands.run_docs(argparse.Namespace(check=True))
    assert docs_commands.run_docs(argparse.Namespace(check=False)) == 0
    assert (repo / doc).read_text() == text
    docs_commands.run_docs(argparse.Namespace(check=True))


def test_results_rows_follow_the_json(readme_results, tmp_path):
    results = tmp_path / "results"
    shutil.copytree(readme_results.RESULTS, results)
    board = json.loads((results / "scoreboard.json").read_text())
    random = board["rows"]["beam-random"]
    mean_random = sum(v["y_min"] for v in random.values()) / len(random)
    # a row added to the section flows through, with its ratio to random on the same fields
    board["rows"]["beam-new-row"] = {f: {"y_min": 2 * v["y_min"]} for f, v in random.items()}
    board["rows"]["beam-one-field"] = {"9090": {"y_min": 3 * random["9090"]["y_min"]}}
    (results / "scoreboard.json").write_text(json.dumps(board))
    (results / "physics.json").unlink()
    table = readme_results.render(results)
    assert f"beam-new-row: {2 * mean_random:.3f} m (2.00 × beam-random)" in table
    # (not 3 x random's 9090 divided by random's mean over all fields)
    assert f"beam-one-field: {3 * random['9090']['y_min']:.3f} m (1 field) (3.00 × beam-random on the same fields)" in table
    physics = next(line for line in table.splitlines() if "stepSimulation" in line)
    assert readme_results.NOT_MEASURED in physics and "steps/s" not in physics   # no stale number kept
    empty = readme_results.render(tmp_path / "none")
    rows = [line for line in empty.splitlines()[2:]]
    assert len(rows) == len(readme_results.ROWS) and all(readme_results.NOT_MEASURED in row for row in rows)


def test_rows_measured_on_an_older_model_of_the_world_are_marked(readme_results):
    """A row measured before the box bodies, the hinge reward or issue 31's friction says so in the table."""
    mark = readme_results.physics_mark
    assert mark("2026-12-14 10:00 UTC", reward=True) == " *(capsule)*"
    assert mark("2026-12-20 10:00 UTC", reward=True) == " *(paper reward, default friction)*"
    assert mark("2026-12-20 10:00 UTC", reward=False) == " *(default friction)*"
    assert mark("2026-12-23 16:56 UTC", reward=True) == " *(default friction)*"
    assert mark(readme_results.DEFAULT_FRICTION_UNTIL + " UTC", reward=True) == ""   # the first run on today's
    assert mark("2026-12-24 10:57 UTC", reward=True) == "" and mark(None, reward=True) == ""
    table = (readme_results.REPO / "docs/performance.md").read_text()
    physics = next(line for line in table.splitlines() if line.startswith("| raw `stepSimulation`"))
    assert "default friction" not in physics                 # re-measured on 24 Dec


def test_beams_beside_another_sections_tiered_search_and_cheaper_beams_read_their_shares(readme_results):
    tiered = readme_results.TIERED
    other = {"rows": {tiered: {"1": {"y_min": 4.0, "evaluations": 40_000}, "2": {"y_min": 6.0, "evaluations": 20_000}}}}
    rows = {"a": {"1": {"y_min": 3.8, "evaluations": 3_000}, "2": {"y_min": 6.0, "evaluations": 3_000},
                  "3": {"y_min": 1.0, "evaluations": 9_999}},       # a field the tiered run has not: left out
            "cheap": {"1": {"y_min": 2.0, "evaluations": 500}, "2": {"y_min": 2.0, "evaluations": 500},
                      "3": {"y_min": 1.0, "evaluations": 500}}}
    data = {"fields": [1, 2, 3], "depth": 60, "rows": rows, "also": other}
    cell, met = readme_results.against_tiered(("a", "cheap"))
    text = cell(data)
    assert f"{tiered} (its own run): 5.000 m, 30,000 simulations" in text
    assert "a: 4.900 m = 98% of it with 10.0 × fewer simulations (3,000)" in text and met(data)   # 98 %, 10 x
    rows["a"]["2"]["evaluations"] = 3_200
    assert not met(data)                                           # 9.4 x fewer: not met
    del rows["cheap"]["2"]
    with pytest.raises(readme_results.Missing, match="cheap"):    # a beam row missing a tiered field
        cell(data)
    rows["cheap"]["2"] = {"y_min": 6.0, "evaluations": 1_000}
    cell, met = readme_results.cheaper_beams("a", ("cheap",))
    # on a's 3 fields: a 3.600 m with 5,400 simulations, cheap 3.000 m (83 %) with 667 (12 %)
    text = cell(data)
    assert "a: 3.600 m, 5,400 simulations; cheap: 3.000 m (83%) with 667 (12%)" in text and not met(data)
    rows["cheap"]["1"]["y_min"] = 3.8 + 1.0
    assert met(data)                                               # 3.933 m >= 3.600 m with 12 % of its simulations


def test_a_plan_that_stands_still_measures_no_fidelity(readme_results):
    """The graph's predicted-vs-executed goal is met only by plans that moved the snake: a 0 % error of a plan that
    went nowhere (the greedy plan of bench/graph.py before 24 Dec, R ~ 1e-6 m) is not a fidelity."""
    def run(error: float, y: float) -> dict:
        return {"relative_error": error, "final_y_min_m": y}
    assert readme_results.fidelity_met({"open_loop": run(0.01, 5.2), "receding_horizon": run(0.0, 5.9)})
    assert not readme_results.fidelity_met({"open_loop": run(0.0, 2e-6), "receding_horizon": run(0.0, 6e-6)})
    assert not readme_results.fidelity_met({"open_loop": run(0.21, 5.2), "receding_horizon": run(0.0, 5.9)})
    with pytest.raises(readme_results.Missing):
        readme_results.fidelity_met({"open_loop": run(0.0, 5.2)})


def test_a_new_models_rows_are_read_beside_an_earlier_runs_baselines_on_the_same_fields_only(readme_results):
    """with_rows_of_also: a section holding only a new model's rows is read beside the named rows of another section,
    and refused (Missing) when those rows are absent or ran on other fields."""
    base = {"beam-random": {"1": {"y_min": 2.0}, "2": {"y_min": 2.0}}, "gait (best direction)": {"1": {"y_min": 1.0},
                                                                                               "2": {"y_min": 1.0}}}
    data = {"fields": [1, 2], "depth": 60, "rows": {"new": {"1": {"y_min": 3.0}, "2": {"y_min": 4.0}}},
            "also": {"rows": base}}
    labels = ("beam-random", "gait (best direction)")
    cell = readme_results.with_rows_of_also(readme_results.SCOREBOARD_CELL, labels)(data)
    assert "new: 3.500 m (1.75 × beam-random)" in cell and "beam-random: 2.000 m" in cell
    met = readme_results.with_rows_of_also(lambda d: readme_results.random_ratio_met(d, "new"), labels)
    assert met(data) and not met({**data, "rows": {"new": {"1": {"y_min": 3.0}, "2": {"y_min": 3.0}}}})   # 1.5 x
    with pytest.raises(readme_results.Missing, match="also/rows/gait"):
        readme_results.with_rows_of_also(readme_results.SCOREBOARD_CELL, labels)(
            {**data, "also": {"rows": {"beam-random": base["beam-random"]}}})
    with pytest.raises(readme_results.Missing, match="on the fields 1, 2, 3"):    # the earlier run had 2 fields
        readme_results.with_rows_of_also(readme_results.SCOREBOARD_CELL, labels)({**data, "fields": [1, 2, 3]})


pytestmark = pytest.mark.timeout(900)


@pytest.mark.reliability("CLI arguments", "`snake actions | head` (a reader that closed the pipe): exit 141 quietly, "
                                          "no BrokenPipeError traceback")
@pytest.mark.parametrize("args", [["actions"], ["terrains"], ["actions", "--json"]])
def test_a_closed_pipe_ends_a_command_quietly(args):
    import subprocess
    import sys

    from conftest import REPO
    proc = subprocess.Popen([sys.executable, "-m", "snake_cli.main", *args], cwd=REPO, stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE, text=True)
    proc.stdout.close()            # the reader is gone before the command writes a byte (as `head` after its lines)
    try:
        _, err = proc.communicate(timeout=60)
    finally:
        if proc.poll() is None:
            proc.kill()
    assert proc.returncode == 141, err
    assert "Traceback" not in err and "BrokenPipeError" not in err and err == "", err


@pytest.mark.reliability("CLI arguments", "an argument error of collect / train / blend / evaluate / render comes before the "
                                          "heavy imports (scikit-learn, scipy, matplotlib: 2-4 s), exit 2")
@pytest.mark.parametrize("command, args", [("collect", ["--depth", "x"]), ("train", ["--kind", "x"]),
                                           ("blend", ["--shares", "x"]), ("evaluate", ["--bogus"]),
                                           ("render", ["bag", "--fps", "abc"])])
def test_argument_errors_come_before_the_heavy_imports(command, args):
    import subprocess
    import sys

    from conftest import REPO
    probe = ("import sys\nfrom snake_cli.main import main\n"
             "try:\n"
             f"    main({[command, *args]!r})\n"
             "except SystemExit as exc:\n"
             "    code = exc.code\n"
             "heavy = sorted(m for m in ('sklearn', 'scipy', 'matplotlib') if m in sys.modules)\n"
             "print(code, ','.join(heavy) or '-')\n")
    result = subprocess.run([sys.executable, "-c", probe], cwd=REPO, capture_output=True, text=True, timeout=120)
    assert result.stdout.split() == ["2", "-"], (result.stdout, result.stderr[-2000:])
    assert "error:" in result.stderr


START = 90.0


# --- snake render arguments (item 8) ----------------------------------------------------------------------
@pytest.mark.reliability("CLI arguments", "render --fps 1e-5 / 1e9 / nan, -o into a missing folder: one-line error, exit 2, "
                                          "no file written, no folder created")
@pytest.mark.parametrize("extra, fragment", [(["--fps", "1e-5"], "--fps must be between"),
                                              (["--fps", "1e9"], "--fps must be between"),
                                              (["--fps", "nan"], "expected a positive number"),
                                              (["-o", "{missing}/deeper/f.gif"], "does not exist"),
                                              (["--plot", "{missing}/plot.png"], "does not exist")])
def test_render_bad_arguments_write_nothing(tmp_path, extra, fragment):
    from test_bag_files import simulated_bag

    bag = tmp_path / "sim"
    simulated_bag(bag, [15])
    before = sorted(p.name for p in bag.iterdir())
    missing = tmp_path / "missing"
    extra = [e.replace("{missing}", str(missing)) for e in extra]
    result = run_snake("render", str(bag), *extra, timeout=300)
    assert result.returncode == 2, result.stderr
    assert fragment in result.stderr and "Traceback" not in result.stderr, result.stderr
    assert len(result.stderr.strip().splitlines()) == 1, result.stderr
    assert sorted(p.name for p in bag.iterdir()) == before, "nothing written beside the bag"
    assert not missing.exists()
