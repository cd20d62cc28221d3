"""``vgai experiment``: the table specs, cell configs and keys, and which weights a cell uses."""

from __future__ import annotations

import pytest

from vgai_train.experiments import TABLES, Runner, cell_configs, cell_key, shipped_match


@pytest.mark.parametrize("name", sorted(TABLES))
def test_every_paper_row_has_one_number_per_column(name):
    t = TABLES[name]
    for comm in t.comms:
        assert set(t.paper[comm]) == set(t.rows)
        assert all(len(v) == len(t.values) for v in t.paper[comm].values())


def test_cells_carry_the_column_value_and_the_budget():
    t = TABLES["II"]
    flock, train = cell_configs(t, "published-code", "disk", 1, "dagnn", 300)
    assert flock.dynamics == "published-code" and train.taps == 2 and train.updates == 300
    assert cell_key(flock, train) == "disk-dagnn-taps2-u300"
    flock, train = cell_configs(TABLES["V"], "paper", "disk", 2.0, "grnn", 500)
    assert flock.radius == 2.0 and train.hidden == 128 and list(train.readout) == [128]
    assert cell_key(flock, train) == "disk-grnn-radius2-u500"
    flock, train = cell_configs(TABLES["III"], "paper", "knn", 12, "vis-grnn", 500)
    assert train.features == 12 and "features12" in cell_key(flock, train)


def test_the_default_paper_cell_is_the_shipped_checkpoint_and_others_are_not():
    flock, train = cell_configs(TABLES["IV"], "paper", "disk", 3.0, "dagnn", 500)
    ckpt = shipped_match(flock, train)
    assert ckpt is not None and ckpt.name == "dagnn-disk"
    for dyn, v in (("published-code", 3.0), ("paper", 2.0)):
        flock, train = cell_configs(TABLES["IV"], dyn, "disk", v, "dagnn", 500)
        assert shipped_match(flock, train) is None


def test_a_dry_run_trains_nothing_and_says_what_it_would(tmp_path):
    runner = Runner("published-code", tmp_path, 500, [1000], rows=["dagnn"], comms=["disk"],
                    dry_run=True)
    cells = runner.run(TABLES["V"])
    assert [c.source.split()[0] for c in cells] == ["would"] * 3 and not runner.trained
    assert not any(tmp_path.rglob("model.pt"))


def test_a_shipped_cell_is_found_without_its_run_and_keeps_its_scores(tmp_path, monkeypatch):
    """--ship copies a trained GRNN cell into the zoo; a later call without runs/ uses it, and
    the evaluation cache, keyed by the weights' hash, serves the shipped copy's scores."""
    import dataclasses
    import shutil

    zoo = tmp_path / "zoo"
    zoo.mkdir()
    monkeypatch.setenv("VGAI_CHECKPOINTS", str(zoo))
    t = TABLES["V"]
    one = dataclasses.replace(t, values=(1.0,), paper={"disk": {r: (None,) for r in t.rows}})
    out = tmp_path / "runs"
    first = Runner("paper", out, 2, [1000], rows=["local", "grnn"], comms=["disk"],
                   ship=True)
    cells = {c.row: c for c in first.run(one)}
    cell = zoo / "experiments" / "paper" / "disk-grnn-radius1-u2"
    assert first.shipped == [str(cell)] and (cell / "model.pt").is_file()
    assert cells["grnn"].source == "shipped cell disk-grnn-radius1-u2"
    assert cells["grnn"].ours is not None and len(first.trained) == 1
    scores = sorted((out / "paper" / "eval").iterdir())

    shutil.rmtree(out / "paper" / "disk-grnn-radius1-u2")  # runs/ did not survive
    again = Runner("paper", out, 2, [1000], train_rows=(), rows=["local", "grnn"],
                   comms=["disk"])
    cells2 = {c.row: c for c in again.run(one)}
    assert not again.trained and sorted((out / "paper" / "eval").iterdir()) == scores
    assert cells2["grnn"].ours == cells["grnn"].ours

    fresh = Runner("paper", tmp_path / "elsewhere", 2, [1000], train_rows=(),
                   rows=["grnn"], comms=["disk"])
    assert [c.ours for c in fresh.run(one)] == [cells["grnn"].ours]  # re-scored, same number
