"""Seed and configuration sweeps on Ray Tune: a grid of configurations x seeds, each trial one call of
``spacebot.train`` on one CPU, every run saved under one directory that ``cargo xtask benchmark
--runs`` reads.

On a laptop ``ray.init()`` uses the local cores; on a cluster ``ray.init(address="auto")`` (or the head's
address) runs the same script, with ``storage_path`` on storage every node mounts (a shared file
system: each trial writes its run into ``storage_path/<name>/<label>-seed<k>``, and the benchmark reads
them from there). Ray is an optional dependency (``pip install "./python[tune]"``).
"""

from __future__ import annotations

import copy
import os
import pathlib
from typing import Any


def _trial(config: dict[str, Any]) -> dict[str, Any]:
    import spacebot
    from ray import tune

    run_config = copy.deepcopy(config["base"])
    run_config["seed"] = int(config["seed"])
    out = pathlib.Path(config["root"]) / f"{config['label']}-seed{config['seed']}"
    last: dict[str, Any] = {}

    def report(row: dict) -> None:
        last.update(row)

    spacebot.train(run_config, str(out), callback=report, force=bool(config.get("force", False)))
    result = {"run": str(out), "test_success": last.get("test_success"), "epoch": last.get("epoch")}
    tune.report(result)
    return result


def sweep(
    configs: dict[str, dict[str, Any]],
    seeds: list[int],
    storage_path: str,
    name: str = "spacebot-sweep",
    force: bool = False,
) -> dict[str, list[str]]:
    """Trains every configuration of ``configs`` (label -> ``config.toml`` dict) with every seed of
    ``seeds``, one trial per CPU, into ``storage_path/name/<label>-seed<k>``. Returns, per label, the
    run directories, ready for ``cargo xtask benchmark --runs LABEL=DIR1,DIR2,...``. Call
    ``ray.init(...)`` first to choose the local cores or a cluster."""
    import ray
    from ray import tune

    if not ray.is_initialized():
        ray.init()
    root = pathlib.Path(storage_path).resolve() / name
    root.mkdir(parents=True, exist_ok=True)
    space = {
        "label": tune.grid_search(sorted(configs)),
        "seed": tune.grid_search([int(s) for s in seeds]),
        "root": str(root),
        "force": force,
    }
    # The configuration of a label goes in by label (grid search cannot index a dict by another axis).
    bases = {label: copy.deepcopy(c) for label, c in configs.items()}

    def trainable(config: dict[str, Any]) -> dict[str, Any]:
        return _trial({**config, "base": bases[config["label"]]})

    tuner = tune.Tuner(
        tune.with_resources(trainable, {"cpu": 1}),
        param_space=space,
        run_config=tune.RunConfig(name=name, storage_path=str(pathlib.Path(storage_path).resolve())),
    )
    results = tuner.fit()
    errors = [r.error for r in results if r.error is not None]
    if errors:
        raise RuntimeError(f"{len(errors)} trial(s) failed; the first: {errors[0]}")
    runs: dict[str, list[str]] = {label: [] for label in configs}
    for label in sorted(configs):
        for seed in seeds:
            runs[label].append(os.fspath(root / f"{label}-seed{seed}"))
    return runs


def benchmark_runs_argument(runs: dict[str, list[str]]) -> list[str]:
    """The ``--runs`` arguments of ``cargo xtask benchmark`` for a sweep's result."""
    return [f"{label}={','.join(dirs)}" for label, dirs in sorted(runs.items())]
