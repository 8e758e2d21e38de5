"""The PPO example trains for a tiny budget and writes its agent, which the evaluation drives."""

import json
import subprocess
import sys

from conftest import ROOT
from depthnav.envs import evaluate


def test_the_ppo_example_trains_and_its_agent_is_evaluated(tmp_path):
    out = tmp_path / "ppo"
    proc = subprocess.run([sys.executable, str(ROOT / "examples" / "ppo_forest.py"), "--steps", "64", "--n-steps", "32",
                           "--batch-size", "32", "--out", str(out)], capture_output=True, text=True, cwd=ROOT,
                          timeout=300)
    assert proc.returncode == 0, proc.stderr
    run = json.loads((out / "run.json").read_text())
    assert run["trained_steps"] == 64 and (out / "ppo.zip").is_file()
    assert not (out / "ppo.partial.zip").exists()
    figures = tmp_path / "eval.json"
    assert evaluate.main(["--ppo", str(out / "ppo.zip"), "--episodes", "1", "--json", str(figures)]) == 0
    result = json.loads(figures.read_text())
    assert result["episodes"] == 1 and sum(result["outcomes"].values()) == 1
    assert 0.0 <= result["wilson95"][0] <= result["success_rate"] <= result["wilson95"][1] <= 1.0
