"""``train-explorer``: from a named configuration to an explorer file that
carries it, the data on disk, resumable, and bad input refused."""

from __future__ import annotations

import json
import subprocess

import numpy as np
import pytest

from curiosity_mapper.cli.base import cli_argv
from curiosity_mapper.common.errors import ConfigError
from curiosity_mapper.explorer_train import available, resolve, training_seeds

# one worker, one torch thread: the suite runs beside it on two cores, and timed tests
# (an actor stopping within 5 s) missed their mark beside a two-thread fit
SMALL = ["data.flats=4", "model.epochs=1", "validation.flats=1", "run.workers=1", "model.threads=1"]


def test_the_shipped_configuration_resolves_and_overrides_are_typed():
    assert "explorer" in available()
    cfg, name = resolve("explorer", ["data.flats=7", "run.seed=2"])
    assert name == "explorer" and cfg.data.flats == 7
    assert training_seeds(cfg)[0] == cfg.data.first_seed + 200_000  # seed 2's own flats
    with pytest.raises(ConfigError, match="no explorer configuration"):
        resolve("no-such")
    with pytest.raises(ConfigError, match="no such key"):
        resolve("explorer", ["data.flatz=3"])
    with pytest.raises(ConfigError, match="threshold"):
        resolve("explorer", ["rule.threshold=1.5"])
    with pytest.raises(ConfigError, match="tour"):
        resolve("explorer", ["rule.tour=-2"])
    with pytest.raises(ConfigError, match="data.poses must be truth or rbpf"):
        resolve("explorer", ["data.poses=slam"])


def test_a_small_run_makes_a_file_that_carries_its_configuration_and_resumes(tmp_path):
    import torch

    from curiosity_mapper.actors.explorer import load_explorer

    out = tmp_path / "run"
    argv = cli_argv("train-explorer", "--out", str(out), "--json")
    for item in SMALL:
        argv += ["--set", item]
    done = subprocess.run(argv, capture_output=True, text=True, timeout=600)
    assert done.returncode == 0, done.stderr
    result = json.loads(done.stdout.strip().splitlines()[-1])
    assert result["config"] == "explorer-rbpf" and set(result["vs_nearest"]) == {"ratio", "ci95"}
    assert "collected 4/4" in done.stderr and "epoch 1/1" in done.stderr
    shards = sorted((out / "data").glob("flat_*.npz"))
    assert len(shards) == 4
    with np.load(shards[0]) as f:
        assert f["fine"].shape[1:] == (32, 32) and len(f["area"]) == len(f["phi"]) > 0
    rule, meta = load_explorer(out / "explorer.pt")
    assert meta["config"] == "explorer-rbpf" and meta["train_config"]["data"]["flats"] == 4
    assert meta["chooser"]["merge"] == 2  # the default is the shipped explorer's configuration
    assert meta["train_config"]["data"]["poses"] == "rbpf"  # collected on the filter's maps
    assert "rbpf poses" in (out / "logs" / "collector0.log").read_text()
    named, _ = resolve("explorer-rbpf")
    assert meta["rule"] == {
        "decay": named.rule.decay,
        "threshold": named.rule.threshold,
        "tour": named.rule.tour,
        "keep_m": named.rule.keep_m,
        "tiny": named.data.tiny,
    }
    assert (rule.tour, rule.keep_m) == (named.rule.tour, named.rule.keep_m) and rule.tour > 0
    assert meta["chooser"]["sweep"] == named.chooser.sweep > 0  # the [chooser] section's endgame
    assert meta["validation"]["worlds"] == "flat:validation:1" and rule.net is not None
    assert json.loads((out / "validation.json").read_text())["runs"]
    # a second sitting keeps the shards and the fit
    stamp = shards[0].stat().st_mtime_ns
    fit = torch.load(out / "fit.pt", weights_only=False)["state"]
    again = subprocess.run(argv + ["--resume"], capture_output=True, text=True, timeout=600)
    assert again.returncode == 0, again.stderr
    assert "collecting" not in again.stderr and "kept" in again.stderr
    assert shards[0].stat().st_mtime_ns == stamp
    kept = torch.load(out / "fit.pt", weights_only=False)["state"]
    assert all(torch.equal(fit[k], kept[k]) for k in fit)
    # without --resume a used folder is refused
    refused = subprocess.run(argv, capture_output=True, text=True, timeout=120)
    assert refused.returncode == 2 and "--resume" in refused.stderr, refused.stderr


def test_config_lists_and_shows_the_explorer_configurations(tmp_path):
    def cli(*args):
        done = subprocess.run(cli_argv(*args), capture_output=True, text=True, timeout=120)
        assert done.returncode == 0, done.stderr
        return done.stdout

    listing = json.loads(cli("config", "list", "--json").strip().splitlines()[-1])
    assert (
        set(listing["explorer_configs"])
        == set(available())
        >= {
            "explorer",
            "explorer-10cm",
            "explorer-rbpf",
        }
    )
    assert "paper" in listing["configs"]  # the train configurations stay where they were
    shown = cli("config", "show", "explorer-10cm", "--set", "run.seed=1")
    assert "train-explorer --config THIS_FILE" in shown
    path = tmp_path / "mine.toml"
    path.write_text(shown)
    again, _ = resolve(str(path))
    named, _ = resolve("explorer-10cm", ["run.seed=1"])
    assert again == named and again.data.merge == 2
    as_json = json.loads(cli("config", "show", str(path), "--json").strip().splitlines()[-1])
    assert as_json["data"]["merge"] == 2 and as_json["run"]["seed"] == 1
