"""The DAgger tables of `make dagger`, from real navigate runs, a real on-policy file and a real
evaluate JSON laid out as the recipe lays them out."""

import json
import shutil

from conftest import cli
from depthnav.navigate import dagger_table


def _cells(line):
    return [c.strip() for c in line.strip("|").split("|")]


def test_the_tables_read_each_model_s_runs_samples_and_offline_metrics(tmp_path, compact_runs):
    model = compact_runs.model("collision_free")
    nav = ("navigate", "--model", str(model), "--planners", "learned_to_goal", "--knowledge", "perception",
           "--barrels", "3", "--scenes", "2")
    first = tmp_path / "eval" / "iter0" / "paper" / "forest"
    first.parent.mkdir(parents=True)
    assert cli(*nav, "--out", str(first)).returncode == 0
    shutil.copytree(first, tmp_path / "eval" / "iter1" / "paper" / "forest")  # model 1 stands in: the same drives
    (tmp_path / "iter0").mkdir()
    made = cli("generate", "--from-run", str(first), "--out", str(tmp_path / "iter0" / "onpolicy_forest.h5"))
    assert made.returncode == 0, made.stderr
    again = shutil.copy(compact_runs.checkpoint(), tmp_path / "model1.pt")  # model 1's checkpoint stands in
    evaluated = cli("evaluate", "--checkpoint", str(compact_runs.checkpoint()), "--checkpoint", str(again),
                    "--data", str(compact_runs.val), "--json", str(tmp_path / "eval" / "offline_0start.json"))
    assert evaluated.returncode == 0, evaluated.stderr
    # A `make stack` directory with the classical planners' run of the same stack and world.
    classical = tmp_path / "stack" / "forest" / "paper"
    classical.parent.mkdir(parents=True)
    assert cli("navigate", "--planners", "exhaustive,dwa", "--knowledge", "perception", "--barrels", "3",
               "--scenes", "2", "--out", str(classical)).returncode == 0
    offline = dagger_table.offline_rows(tmp_path)
    assert offline[0] == "| model | on-policy samples | start: AUC · top-5 · of achievable |" and len(offline) == 4
    metrics = [v for k, v in json.loads((tmp_path / "eval" / "offline_0start.json").read_text())["columns"].items()
               if not k.startswith("baseline")][0]
    states = int(made.stdout.split()[1])  # "wrote N samples ..."
    for i, line in enumerate(offline[2:]):
        assert _cells(line)[1:] == [str(states if i else 0),  # model 1 was trained on model 0's states
                                    f"{metrics['roc_auc']:.3f} · {metrics['top5_precision']:.3f} · "
                                    f"{metrics['top5_of_achievable']:.3f}"]
    loop = dagger_table.closed_loop_rows(tmp_path, tmp_path / "stack")
    assert loop[0] == "| stack | world | start-pose (0) | DAgger 1 | best classical |" and len(loop) == 3
    summary = json.loads((first / "summary.json").read_text())[0]
    rivals = json.loads((classical / "summary.json").read_text())
    best = max(rivals, key=lambda e: e["success"])
    assert _cells(loop[2]) == ["paper", "forest, 3 barrels", dagger_table.success_cell(summary),
                               dagger_table.success_cell(summary), f"{best['planner']} {dagger_table.success_cell(best)}"]


def test_the_table_refuses_a_missing_directory(tmp_path, capsys):
    assert dagger_table.main([str(tmp_path / "none")]) == 2
    assert "usage:" in capsys.readouterr().err
