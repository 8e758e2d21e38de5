"""The DAgger table of `make dagger`, from real navigate runs, a real on-policy file and a real
evaluate JSON laid out as the recipe lays them out."""

import json
import shutil

from conftest import cli
from depthnav.navigate import dagger_table


def test_the_table_reads_each_iteration_s_runs_samples_and_offline_metrics(tmp_path, compact_runs):
    model = compact_runs.model("collision_free")
    nav = ("navigate", "--model", str(model), "--planners", "learned_to_goal", "--knowledge", "perception",
           "--barrels", "3", "--scenes", "2")
    first = tmp_path / "eval" / "iter0" / "forest"
    first.parent.mkdir(parents=True)
    assert cli(*nav, "--out", str(first)).returncode == 0
    shutil.copytree(first, tmp_path / "eval" / "iter1" / "forest")  # model 1 stands in: the same drives
    (tmp_path / "iter0").mkdir()
    made = cli("generate", "--from-run", str(first), "--out", str(tmp_path / "iter0" / "onpolicy_forest.h5"))
    assert made.returncode == 0, made.stderr
    again = shutil.copy(compact_runs.checkpoint(), tmp_path / "model1.pt")  # model 1's checkpoint stands in
    evaluated = cli("evaluate", "--checkpoint", str(compact_runs.checkpoint()), "--checkpoint", str(again),
                    "--data", str(compact_runs.val),
                    "--json", str(tmp_path / "eval" / "offline_0start.json"))
    assert evaluated.returncode == 0, evaluated.stderr
    lines = dagger_table.rows(tmp_path)
    assert lines[0].startswith("| model | on-policy samples | top-5 / AUC, start | forest 3 |")
    summary = json.loads((first / "summary.json").read_text())[0]
    metrics = [v for k, v in json.loads((tmp_path / "eval" / "offline_0start.json").read_text())["columns"].items()
               if not k.startswith("baseline")][0]
    states = int(made.stdout.split()[1])  # "wrote N samples ..."
    for i, line in enumerate(lines[2:]):
        cells = [c.strip() for c in line.strip("|").split("|")]
        assert cells[1] == str(states if i else 0)  # model 1 was trained on model 0's states
        assert cells[2] == f"{metrics['top5_precision']:.3f} / {metrics['roc_auc']:.3f}"
        assert cells[3] == dagger_table.success_cell(summary)
    assert len(lines) == 4


def test_the_table_refuses_a_missing_directory(tmp_path, capsys):
    assert dagger_table.main([str(tmp_path / "none")]) == 2
    assert "usage:" in capsys.readouterr().err
