"""CLI: train, resume, evaluate, burn-in and plot, on tiny settings."""

import pytest
import torch

from kuka_rl.cli import main
from kuka_rl.training.common import load_burn_in

torch.set_num_threads(1)

SETS = ["--set", "learner_node.batch_size=4", "--set", "learner_node.warmup_steps=3",
        "--set", "learner_node.tensorboard=false", "--set", "learner_node.agent_params.hidden_sizes=[8]"]


def test_train_resume_evaluate_burn_in_plot(tmp_path, capsys):
    run = tmp_path / "run"
    argv = ["train", "--config", "config/ddpg_per.yaml", "--episodes", "1", "--out", str(run), *SETS]
    assert main(argv) == 0
    assert "1 episodes" in capsys.readouterr().out
    with pytest.raises(SystemExit) as exc:  # refuses to overwrite a run
        main(argv)
    assert exc.value.code == 2 and "--resume" in capsys.readouterr().err
    assert main([*argv, "--resume"]) == 0
    assert "2 episodes" in capsys.readouterr().out
    assert main(["train", "--resume", "--out", str(run), "--episodes", "1"]) == 0  # the run's own config
    assert "3 episodes" in capsys.readouterr().out

    assert main(["evaluate", "--checkpoint", str(run), "--split", "test", "--episodes", "2"]) == 0
    out = capsys.readouterr().out
    assert "Wilson 95% interval" in out and "per object" in out

    burn = tmp_path / "burn.safetensors"
    assert main(["burn-in", "--checkpoint", str(run), "--transitions", "10", "--out", str(burn)]) == 0
    arrays, meta = load_burn_in(burn)
    assert len(arrays["reward"]) == 10 and meta["action_type"] == "continuous"

    assert main(["plot", str(run), "--out", str(tmp_path / "plots")]) == 0
    assert (tmp_path / "plots" / "training_curves.png").stat().st_size > 0


@pytest.mark.parametrize(
    "argv, message",
    [
        (["train", "--config", "config/ddpg.yaml", "--set", "learner_node.batch_sise=3"], "batch_sise"),
        (["train", "--config", "nope.yaml"], "does not exist"),
        (["evaluate", "--checkpoint", "/nonexistent/run"], "does not exist"),
        (["train", "--config", "config/ddpg.yaml", "--resume", "--out", "/nonexistent/run"], "no checkpoint"),
        (["train", "--episodes", "1"], "--config is required"),
        (["train", "--resume"], "--resume needs --out"),
    ],
)
def test_bad_training_commands_are_clear_errors(argv, message, capsys):
    with pytest.raises(SystemExit) as exc:
        main(argv)
    assert exc.value.code == 2 and message in capsys.readouterr().err
