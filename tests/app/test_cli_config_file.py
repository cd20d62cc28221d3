"""--config FILE (TOML or JSON, a run's own config.json), --print-config round trips, flags over
the file, unknown keys rejected; eval and plot resolve a checkpoint's flock config alike, and an
explicitly passed flag always wins (the plot --steps 100 bug); the ci vision-weights warning."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from vgai.cli import main
from vgai.cli_config import smoke_test_warning
from vgai_train.checkpoint import untrained_checkpoint
from vgai_train.config import preset


def _printed(capsys, argv: list[str]) -> dict:
    assert main(argv) == 0
    return json.loads(capsys.readouterr().out)


def test_train_print_config_is_rerunnable_as_a_run_config(tmp_path, capsys):
    base = ["train", "--arch", "grnn", "--preset", "ci", "--out", str(tmp_path / "o")]
    doc = _printed(capsys, [*base, "--hidden", "12", "--print-config"])
    assert set(doc) == {"flock", "train", "render"} and doc["train"]["hidden"] == 12
    run_config = tmp_path / "config.json"  # what vgai train writes: + image_shape
    run_config.write_text(json.dumps({**doc, "image_shape": None}))
    again = _printed(capsys, ["train", "--config", str(run_config), "--out", str(tmp_path / "p"),
                              "--print-config"])
    assert again == doc
    over = _printed(capsys, ["train", "--config", str(run_config), "--out", str(tmp_path / "p"),
                             "--lr", "0.01", "--n", "6", "--print-config"])
    assert over["train"]["lr"] == 0.01 and over["flock"]["n"] == 6
    assert over["train"]["hidden"] == 12


def test_toml_config_and_flat_files(tmp_path, capsys):
    toml = tmp_path / "c.toml"
    toml.write_text('[flock]\nn = 12\ncomm = "knn"\nk_nn = 3\n\n[runtime]\nwait_recorder = true\n')
    doc = _printed(capsys, ["swarm", "--config", str(toml), "--print-config"])
    assert doc["flock"]["n"] == 12 and doc["flock"]["comm"] == "knn"
    assert doc["runtime"]["wait_recorder"] is True
    flat = tmp_path / "flat.json"
    flat.write_text(json.dumps({"n": 9, "steps": 7}))
    doc = _printed(capsys, ["eval", "--config", str(flat), "--steps", "5", "--print-config"])
    assert doc["flock"]["n"] == 9 and doc["flock"]["steps"] == 5


@pytest.mark.parametrize("content, message", [
    ({"flock": {"n": 8, "nn": 3}}, "unknown --config"),
    ({"flock": {"n": 8}, "trian": {}}, "unknown sections ['trian']"),
])
def test_unknown_keys_in_a_config_file_are_rejected(tmp_path, capsys, content, message):
    path = tmp_path / "bad.json"
    path.write_text(json.dumps(content))
    assert main(["train", "--arch", "dagnn", "--config", str(path), "--out", str(tmp_path / "o"),
                 "--print-config"]) == 2
    assert message in capsys.readouterr().err


def test_eval_and_plot_resolve_a_checkpoint_config_alike(tmp_path, capsys):
    ckpt = untrained_checkpoint("dagnn", tmp_path / "ck")
    ci = preset("ci", "dagnn")[0]
    eval_doc = _printed(capsys, ["eval", "--controller", "dagnn", "--checkpoint", str(ckpt),
                                 "--print-config"])
    plot_doc = _printed(capsys, ["plot", "--controller", "dagnn", "--checkpoint", str(ckpt),
                                 "--out", str(tmp_path / "f.png"), "--print-config"])
    assert eval_doc == plot_doc and eval_doc["flock"]["n"] == ci.n
    assert eval_doc["flock"]["steps"] == ci.steps


def test_plot_flag_equal_to_the_default_still_overrides_the_checkpoint(tmp_path, capsys):
    """The ci checkpoint has 30 steps; --steps 100 (the FlockConfig default) must win."""
    ckpt = untrained_checkpoint("dagnn", tmp_path / "ck")
    png = tmp_path / "fig8.png"
    assert main(["plot", "--controller", "local,dagnn", "--checkpoint", str(ckpt),
                 "--instants", "0,10,50,100", "--steps", "100", "--out", str(png)]) == 0
    assert png.stat().st_size > 0


def test_ci_vision_checkpoint_warns(tmp_path):
    flock, train, render = preset("ci", "vis-grnn")
    ck = tmp_path / "vis"
    ck.mkdir()
    (ck / "config.json").write_text(json.dumps({"flock": flock.to_dict(),
                                                "train": train.to_dict(), "render": render}))
    assert "smoke test weights, not a trained controller" in smoke_test_warning("vis-grnn", ck)
    paper = preset("paper", "vis-grnn")[1]
    (ck / "config.json").write_text(json.dumps({"flock": flock.to_dict(),
                                                "train": paper.to_dict(), "render": render}))
    assert smoke_test_warning("vis-grnn", ck) is None
    assert smoke_test_warning("dagnn", Path("nowhere")) is None
