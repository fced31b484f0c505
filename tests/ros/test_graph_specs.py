"""What `kuka_rl launch` starts: one /clock publisher, the run directory handed to the learner."""

from kuka_rl.devtools.launch import graph_specs


def test_only_the_first_sim_publishes_the_clock_and_the_learner_gets_the_run_dir(tmp_path):
    specs = graph_specs(tmp_path / "params.yaml", actors=3, episodes=5, run_dir=tmp_path / "run", seed=2)
    sims = {s.name: s.argv for s in specs if s.name.endswith("sim_node")}
    assert [next(a for a in argv if a.startswith("seed:=")) for argv in sims.values()] == [
        "seed:=200", "seed:=201", "seed:=202"]  # each pair its own episodes
    assert "publish_clock:=false" not in sims["arm0/sim_node"]
    assert all("publish_clock:=false" in sims[f"arm{k}/sim_node"] for k in (1, 2))
    learner = next(s for s in specs if s.name == "learner_node")
    assert f"out:={tmp_path / 'run'}" in learner.argv and "episodes:=5" in learner.argv
    assert learner.required and all(s.respawn for s in specs if s is not learner)


def test_learner_params_reach_only_the_learner_after_its_files(tmp_path):
    specs = graph_specs(tmp_path / "params.yaml", actors=1, learner_params={"burn_in_file": "/r/b.safetensors",
                                                                            "burn_in_scripted": False})
    learner = next(s for s in specs if s.name == "learner_node")
    tail = learner.argv[learner.argv.index("--params-file") + 2:]
    assert "burn_in_file:=/r/b.safetensors" in tail and "burn_in_scripted:=false" in tail
    assert all("burn_in" not in " ".join(s.argv) for s in specs if s is not learner)
