"""Training from Python: the CLI's run, progress through a callback, Ctrl-C leaving a checkpoint that
resumes, the CLI's refusal to overwrite, and a two-trial Ray Tune sweep that the benchmark reads."""

from __future__ import annotations

import json
import os
import signal
import subprocess

import pytest

import spacebot
from conftest import ROOT, xtask

#: Runs in a few seconds: the integration tests' tiny configuration.
TINY = {
    "strategy": "random-init",
    "seed": 11,
    "epochs": 4,
    "episodes_per_epoch": 3,
    "test_episodes": 2,
    "max_steps": 25,
    "free_eval_every": 2,
    "free_eval_episodes": 3,
    "checkpoint_every": 1,
    "sac": {"hidden": 16, "batch_size": 16, "buffer_size": 400},
    "explore": {"warmup_steps": 40},
}


def test_a_tiny_run_reports_every_epoch_and_saves_a_model(tmp_path):
    rows = []
    assert spacebot.train(TINY, str(tmp_path / "run"), callback=rows.append) == "finished"
    assert [r["epoch"] for r in rows] == [1, 2, 3, 4]
    assert all(0.0 <= r["test_success"] <= 1.0 for r in rows)
    policy = spacebot.ModelPolicy.load(str(tmp_path / "run"))
    assert policy.interface["state"] == "paper"
    # The CLI's rule: an occupied folder is refused unless forced.
    with pytest.raises(spacebot.SpacebotError, match="already holds a model or run"):
        spacebot.train(TINY, str(tmp_path / "run"))
    assert spacebot.train(TINY, str(tmp_path / "run"), force=True) == "finished"


def test_the_same_config_from_python_and_the_cli_trains_the_same_run(tmp_path):
    spacebot.train(TINY, str(tmp_path / "py"), ceiling=False)
    config = tmp_path / "tiny.toml"
    lines = []
    for key, value in TINY.items():
        if not isinstance(value, dict):
            lines.append(f"{key} = {value!r}".replace("'", '"'))
    for table in ("sac", "explore"):
        lines.append(f"[{table}]")
        lines.extend(f"{k} = {v!r}" for k, v in TINY[table].items())
    config.write_text("\n".join(lines) + "\n")
    xtask("train", "--config", str(config), "--out", str(tmp_path / "cli"), "--no-ceiling")
    # One seed, one configuration, one trainer: the same actor, byte for byte.
    saved = lambda run: sorted(p for p in run.iterdir() if p.name.startswith("save-"))[-1]
    a = (saved(tmp_path / "py") / "actor.safetensors").read_bytes()
    b = (saved(tmp_path / "cli") / "actor.safetensors").read_bytes()
    assert a == b, "the actors differ"


def test_ctrl_c_leaves_a_checkpoint_that_resumes(tmp_path):
    # Far more epochs than run before the signal lands: the interrupted run must stop well short of
    # its end.
    epochs = 2000
    out = str(tmp_path / "run")
    rows = []

    def interrupt_after_two(row):
        rows.append(row)
        if len(rows) == 2:
            # As a user's Ctrl-C: SIGINT to this process from outside while the run goes on.
            subprocess.Popen(["kill", "-INT", str(os.getpid())])

    # A shell starts a background job with SIGINT ignored, and Python then installs no handler of
    # its own (`nohup bash .ci/run &` failed here): Ctrl-C's handler, as in a terminal.
    previous = signal.signal(signal.SIGINT, signal.default_int_handler)
    try:
        with pytest.raises(KeyboardInterrupt):
            spacebot.train(dict(TINY, epochs=epochs), out, callback=interrupt_after_two)
    finally:
        signal.signal(signal.SIGINT, previous)
    assert 2 <= len(rows) < epochs
    # The resumed run goes on from the checkpoint, not from the start (stopped after one more epoch).
    more = []

    def stop_after_one(row):
        more.append(row)
        raise RuntimeError("one epoch is enough")

    with pytest.raises(RuntimeError, match="one epoch is enough"):
        spacebot.train(None, out, resume=True, callback=stop_after_one)
    assert len(rows) < more[0]["epoch"] < epochs


def test_an_exception_in_the_callback_stops_the_run_with_a_checkpoint(tmp_path):
    def fail(row):
        raise RuntimeError("stop here")

    out = str(tmp_path / "run")
    with pytest.raises(RuntimeError, match="stop here"):
        spacebot.train(dict(TINY, epochs=40), out, callback=fail)
    assert spacebot.train(None, out, resume=True) == "finished"


def test_bad_training_arguments_are_refused(tmp_path):
    with pytest.raises(spacebot.SpacebotError, match="no_such_key|unknown"):
        spacebot.train({"no_such_key": 1}, str(tmp_path / "a"))
    with pytest.raises(spacebot.SpacebotError, match="either a config or resume"):
        spacebot.train(TINY, str(tmp_path / "b"), resume=True)
    with pytest.raises(spacebot.SpacebotError):
        spacebot.train(None, str(tmp_path / "nothing-here"), resume=True)
    with pytest.raises(spacebot.SpacebotError, match="None"):
        spacebot.train({"seed": None}, str(tmp_path / "c"))


def test_a_two_trial_ray_tune_sweep_writes_what_the_benchmark_reads(tmp_path):
    ray = pytest.importorskip("ray")
    from spacebot import tune

    ray.init(num_cpus=2, include_dashboard=False, log_to_driver=False)
    try:
        runs = tune.sweep({"tiny": dict(TINY, epochs=2)}, seeds=[0, 1], storage_path=str(tmp_path / "sweep"))
    finally:
        ray.shutdown()
    assert len(runs["tiny"]) == 2
    for run in runs["tiny"]:
        spacebot.ModelPolicy.load(run)
    out = xtask(
        "benchmark",
        "--policies",
        "gpm",
        "--sets",
        "1",
        "--episodes",
        "20",
        *[a for arg in tune.benchmark_runs_argument(runs) for a in ("--runs", arg)],
        "--out",
        str(tmp_path / "bench"),
    )
    assert "tiny" in (tmp_path / "bench" / "benchmark.md").read_text(), out


def test_a_config_that_names_a_robot_file_trains_the_spatial_arm_and_resumes(tmp_path):
    robot = str(ROOT / "robots" / "spacebot7.urdf")
    config = dict(TINY, robot=robot, state="null-space-margins", action="null-speed-discrete", learner="discrete-sac")
    config["sac"] = dict(TINY["sac"], target_entropy=0.4)
    rows = []
    out = str(tmp_path / "spatial")
    assert spacebot.train(dict(config, epochs=2), out, callback=rows.append, ceiling=False) == "finished"
    # Seven joints: the curriculum's q_m0 columns of the spatial arm.
    assert len(rows) == 2 and "q_m0_deg" in rows[0] and len(rows[0]["q_m0_deg"]) == 7
    with open(tmp_path / "spatial" / "CURRENT") as f:
        save = tmp_path / "spatial" / f.read().strip()
    with open(save / "actor.json") as f:
        assert json.load(f)["provenance"]["robot"] == robot
    # The checkpoint names its robot: it resumes as a spatial run (a planar resume would refuse it).
    assert spacebot.train(None, out, resume=True, ceiling=False) == "finished"
    # What space lacks is refused by name.
    with pytest.raises(spacebot.SpacebotError, match="curriculum"):
        spacebot.train(dict(config, strategy="curriculum"), str(tmp_path / "refused"))
