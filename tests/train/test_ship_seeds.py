"""Shipping one of several training seeds: chosen on the validation seeds, reported on all."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from vgai.cli import main
from vgai_train.ship import select_seed, ship
from vgai_world.core.config import ConfigError

TEST = [1000, 1001, 1002]


def _train(out: Path, *flags: str) -> Path:
    assert main(["train", "--arch", "dagnn", "--preset", "ci", "--out", str(out),
                 "--updates", "20", "--no-eval", *flags]) == 0
    return out


def test_the_seed_best_on_validation_ships_and_the_card_reports_every_seed(tmp_path, capsys):
    ci_run, other = _train(tmp_path / "seed0"), _train(tmp_path / "seed1", "--seed", "1")
    best, rec = select_seed([ci_run, other], TEST)
    assert rec["seeds"] == [0, 1] and rec["validation_seeds"] == list(range(900, 920))
    assert rec["validation"][0] != rec["validation"][1]
    chosen = min(range(2), key=lambda i: rec["validation"][i])
    assert best == [ci_run, other][chosen] and rec["chosen"] == chosen
    # the record's held-out means are vgai eval's, per run
    capsys.readouterr()
    for run, mean in zip([ci_run, other], rec["test"], strict=True):
        assert main(["eval", "--controller", "centralized,dagnn", "--checkpoint", str(run),
                     "--n", "8", "--steps", "30", "--seeds", "1000:1003", "--json"]) == 0
        doc = json.loads(capsys.readouterr().out)["controllers"]
        assert doc["dagnn"]["aggregate"]["normalized_mean"] == pytest.approx(mean, rel=1e-9)
    dest = ship(ci_run, "dagnn-ci", "vgai train --preset ci", "paper", TEST, root=tmp_path,
                seed_runs=[other], check_seeds=1)
    card = json.loads((dest / "card.json").read_text())
    assert card["train_seed"] == rec["chosen"] and card["train_seeds"]["test"] == rec["test"]
    readme = (dest / "README.md").read_text()
    assert f"**{rec['test_mean']:.2f} ± {rec['test_std']:.2f}**" in readme
    assert f"ships (seed {rec['chosen']})" in readme


def test_seed_runs_must_be_one_recipe_and_validation_must_not_touch_the_test_seeds(tmp_path):
    ci_run, other = _train(tmp_path / "a"), _train(tmp_path / "lr", "--lr", "5e-4")
    with pytest.raises(ConfigError, match="not the same recipe"):
        select_seed([ci_run, other], TEST)
    with pytest.raises(ConfigError, match="distinct seeds"):
        select_seed([ci_run, ci_run], TEST)
    with pytest.raises(ConfigError, match="overlap the held-out seeds"):
        select_seed([ci_run], TEST, validation=[1001, 1005])


def test_scores_a_table_cached_for_the_same_weights_are_reused(tmp_path):
    """A table's evaluation cache entry for these weights, config and seeds is read, not
    recomputed (here a planted score shows it was used); the other run is evaluated."""
    from vgai_train.experiments.eval_cache import eval_key
    from vgai_world.core.config import FlockConfig

    a, b = _train(tmp_path / "s0"), _train(tmp_path / "s1", "--seed", "1")
    cfg = FlockConfig.from_dict(json.loads((a / "config.json").read_text())["flock"])
    cache = tmp_path / "eval"
    cache.mkdir()
    (cache / f"{eval_key(cfg, 'dagnn', str(a), TEST)}.json").write_text(
        json.dumps({"aggregate": {"normalized_mean": 123.0}}))
    _, rec = select_seed([a, b], TEST, cache=cache)
    _, fresh = select_seed([a, b], TEST)
    assert rec["test"][0] == 123.0 and rec["test"][1] == fresh["test"][1]
    assert rec["validation"] == fresh["validation"]


def test_a_shipped_checkpoint_gets_its_seed_record_and_only_if_validation_picks_it(tmp_path):
    from vgai_train.ship import record_seeds

    runs = [_train(tmp_path / "s0"), _train(tmp_path / "s1", "--seed", "1")]
    best, rec = select_seed(runs, TEST)
    worse = runs[1] if best == runs[0] else runs[0]
    good = ship(best, "good", "cmd", "paper", TEST, root=tmp_path / "zoo", check_seeds=1)
    bad = ship(worse, "bad", "cmd", "paper", TEST, root=tmp_path / "zoo", check_seeds=1)
    weights = (good / "model.pt").read_bytes()
    record_seeds(good, [worse])
    card = json.loads((good / "card.json").read_text())
    assert card["train_seeds"]["chosen"] == rec["chosen"]
    assert sorted(card["train_seeds"]["seeds"]) == [0, 1]
    assert "Training seeds" in (good / "README.md").read_text()
    assert (good / "model.pt").read_bytes() == weights
    with pytest.raises(ConfigError, match="validation prefers"):
        record_seeds(bad, [best])


def test_a_seed_started_from_the_shipped_copy_of_its_start_run_is_the_same_recipe(tmp_path):
    """Start weights compare by their run's folder name: runs/dagnn-disk/model.pt and
    checkpoints/dagnn-disk/model.pt are one start, dagnn-knn another; any other field, or the
    flock, still tells two recipes apart."""
    from vgai_train.ship import recipe_of

    meta = json.loads((_train(tmp_path / "a") / "config.json").read_text())

    def variant(**train):
        return {"flock": meta["flock"], "train": {**meta["train"], **train}}

    here = variant(init_gnn="/work/runs/dagnn-disk/model.pt")
    assert recipe_of(here) == recipe_of(variant(init_gnn="checkpoints/dagnn-disk/model.pt",
                                                seed=3, threads=2))
    assert recipe_of(here) != recipe_of(variant(init_gnn="checkpoints/dagnn-knn/model.pt"))
    assert recipe_of(here) != recipe_of(variant(init_gnn="/work/runs/dagnn-disk/model.pt",
                                                lr=5e-4))
    assert recipe_of(here) != recipe_of({**here, "flock": {**meta["flock"], "n": 9}})


def test_a_run_without_summary_json_reports_its_wall_time_from_its_curve(tmp_path):
    """Experiment runs write no summary.json; the card still gets the trainer's cumulative
    clock, from curve.csv, and says n/a only when the run has neither."""
    from vgai_train.ship import train_wall_s

    run = _train(tmp_path / "a")
    curve_wall = float((run / "curve.csv").read_text().splitlines()[-1].split(",")[-1])
    (run / "summary.json").unlink(missing_ok=True)
    assert train_wall_s(run) == pytest.approx(curve_wall) and curve_wall > 0
    (run / "summary.json").write_text(json.dumps({"train_wall_s": 12.5}))
    assert train_wall_s(run) == 12.5
    (run / "summary.json").unlink()
    (run / "curve.csv").unlink()
    assert train_wall_s(run) is None
