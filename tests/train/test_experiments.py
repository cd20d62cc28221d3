"""``vgai experiment``: the table specs, cell configs and keys, and which weights a cell uses."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from vgai_agent.architectures import is_vision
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


def test_a_recipe_that_changes_the_data_is_not_the_shipped_run_of_another_recipe():
    """vis-grnn-disk-pretrained ships the pretrained recipe's seed 2; the same cell under a
    recipe that adds episodes, DAgger rounds or augmentation at seed 2 is another run (it
    once resolved to that checkpoint, which trained on 15 + 5 clean episodes)."""
    import dataclasses

    from vgai_train.experiments.cells import relative_path, vision_render
    from vgai_train.recipes import RECIPES

    flock, base = cell_configs(TABLES["II"], "paper", "disk", 3, "vis-grnn", 500)
    found = {}
    for name in ("pretrained", "pretrained-data", "pretrained-dagger", "pretrained-augment",
                 "pretrained-data-augment", "pretrained-data-augment-noise"):
        recipe = RECIPES[name]
        train = recipe.apply(dataclasses.replace(base, seed=2))
        fe = recipe.frontend_for(train, vision_render(train, "disk"))
        train = dataclasses.replace(train, init_cnn=relative_path(fe))
        found[name] = shipped_match(flock, train)
    assert found["pretrained"] is not None and found["pretrained"].name == \
        "vis-grnn-disk-pretrained"
    # a match is only ever the run its own recipe shipped (vis-grnn-disk-augment ships
    # pretrained-data-augment's seed 2)
    for name, ckpt in found.items():
        if ckpt is not None:
            assert json.loads((ckpt / "card.json").read_text())["recipe"] == name, (name, ckpt)
    assert found["pretrained-data"] is None and found["pretrained-augment"] is None
    # the noise range alone tells the two augment recipes apart
    assert found["pretrained-data-augment"] is not None
    assert found["pretrained-data-augment-noise"] is None


def test_a_dry_run_trains_nothing_and_says_what_it_would(tmp_path):
    runner = Runner("published-code", tmp_path, 500, [1000], rows=["dagnn"], comms=["disk"],
                    dry_run=True)
    cells = runner.run(TABLES["V"])
    assert [c.source.split()[0] for c in cells] == ["would"] * 3 and not runner.trained
    assert not any(tmp_path.rglob("model.pt"))


def test_columns_restrict_a_table_with_its_paper_numbers(tmp_path):
    from vgai_world.core.config import ConfigError

    t = TABLES["V"].only("2, 1")
    assert t.values == (1.0, 2.0)
    full = TABLES["V"].paper["disk"]["local"]
    assert t.paper["disk"]["local"] == (full[0], full[2])
    assert TABLES["IX"].only("mountain").values == ("mountain",)
    runner = Runner("published-code", tmp_path, 500, [1000], rows=["dagnn"], comms=["disk"],
                    dry_run=True)
    assert [c.value for c in runner.run(t)] == [1.0, 2.0]
    with pytest.raises(ConfigError, match="no column '3'.*1.0, 1.5, 2.0"):
        TABLES["V"].only("3")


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


def test_image_tables_use_shipped_weights_and_name_what_they_lack(tmp_path, monkeypatch):
    from vgai_train.experiments import to_markdown
    from vgai_train.experiments.image_tables import recipe

    cells = Runner("paper", tmp_path, 500, [1000], dry_run=True).run(TABLES["VIII"])
    assert {c.source for c in cells if is_vision(c.row)} == {
        "shipped vis-dagnn-disk", "shipped vis-grnn-disk"}
    assert {c.source for c in cells if c.row == "grnn"} == {"shipped grnn-disk"}
    assert [c.value for c in cells if c.row == "vis-grnn"] == list(TABLES["VIII"].values)
    assert TABLES["VIII"].render("blur_scaled") == {"degrade": "blur_scaled"}
    assert TABLES["VIII"].render("none") == {}

    runner = Runner("paper", tmp_path, 500, [1000], dry_run=True)
    cells = {(c.row, c.value): c for c in runner.run(TABLES["IX"])}
    assert cells["vis-grnn", "plain"].source == "shipped vis-grnn-disk"
    # no DroNet + DAGNN trained in the mountains is shipped (its GRNN is: the test below)
    assert "transfer" in cells["vis-dagnn", "mountain"].source
    # shipped: the det-grnn and VGG + GRNN cells
    for env in ("plain", "mountain"):
        assert cells["vgg-grnn", env].source == f"shipped cell disk-vis-grnn-vgg-{env}-u500"
        # the VGG + DAGNN starts its CNN from the VGG + GRNN of its column
        assert f"--init-cnn checkpoints/experiments/paper/disk-vis-grnn-vgg-{env}-u500/" \
            "model.pt" in cells["vgg-dagnn", env].command
    for row, env in [(r, e) for r in ("vgg-dagnn", "det-dagnn") for e in ("plain", "mountain")]:
        c = cells[row, env]
        assert c.source == "not trained (budget)" and c.checkpoint is None
        assert c.command.startswith("vgai train --arch vis-") and "--cnn" in c.command
    assert "--init-cnn" not in cells["det-dagnn", "mountain"].command
    det = cells["det-dagnn", "mountain"].command
    assert "--cnn detector --features 180" in det and "--env mountain" in det
    md = to_markdown(TABLES["IX"], "paper", list(cells.values()), "vgai experiment IX", [1000])
    assert "| plain sky | mountain landscape |" in md and "(> 4)" in md and det in md

    # with nothing shipped, the VGG + GRNN cell trains first and its command comes first
    monkeypatch.setenv("VGAI_CHECKPOINTS", str(tmp_path / "empty"))
    bare = {(c.row, c.value): c for c in runner.run(TABLES["IX"])}
    grnn_run = tmp_path / "paper" / "disk-vis-grnn-vgg-mountain-u500"
    assert f"--out {grnn_run}" in bare["vgg-grnn", "mountain"].command
    assert f"--init-cnn {grnn_run}/model.pt" in bare["vgg-dagnn", "mountain"].command
    md = to_markdown(TABLES["IX"], "paper", list(bare.values()), "vgai experiment IX", [1000])
    assert md.index("--out " + str(grnn_run)) < md.index(f"--init-cnn {grnn_run}")
    monkeypatch.undo()

    # a detector cell's recipe is the paper's VGAI recipe with the front-end swapped
    flock, train, render = recipe("det-dagnn", "disk", "mountain", "paper")
    assert (train.arch, train.cnn, train.features, train.aux_state) == ("vis-dagnn",
                                                                        "detector", 180, 0.0)
    assert (train.updates, train.dagger_updates) == (1000, 500)  # the shipped recipe's
    # a cell the runner trains: its --budget in both phases, as in Tables II-VI
    assert "--updates 500" in det and "--dagger-updates" not in det
    assert det.endswith("-u500")
    assert render == {"width": 64, "height": 36, "gray": True, "env": "mountain"}
    assert flock.n == 50 and not any(tmp_path.rglob("model.pt"))

    # once trained, the VGG + DAGNN cell says whose CNN it started from, as Tables II-VI do
    import dataclasses
    import json

    _, train, _ = recipe("vgg-dagnn", "disk", "mountain", "paper", 500)
    run = tmp_path / "paper" / "disk-vis-dagnn-vgg-mountain-u500"
    run.mkdir(parents=True)
    init = f"{grnn_run}/model.pt"
    (run / "config.json").write_text(json.dumps(
        {"train": dataclasses.replace(train, init_cnn=init).to_dict()}))
    (run / "model.pt").write_bytes(b"")  # a dry run reads only the config
    cells = {(c.row, c.value): c for c in runner.run(TABLES["IX"])}
    c = cells["vgg-dagnn", "mountain"]
    assert c.source == f"trained {run}" and c.cnn_from == init
    md = to_markdown(TABLES["IX"], "paper", list(cells.values()), "vgai experiment IX", [1000])
    assert "trained here, CNN from VGAI (VGG + GRNN), 500 updates/phase" in md
    assert cells["det-dagnn", "mountain"].cnn_from is None


def test_a_table_ix_cell_ships_and_is_found_without_its_run(tmp_path, monkeypatch):
    """--ship copies a finished Table IX run of at most 2 MiB into the zoo's cells; a later
    call finds the copy when runs/ is gone (scoring is not what this checks: the evaluation
    is the other tables' and is skipped here)."""
    import shutil

    from vgai_train.experiments.image_tables import recipe, run_key

    zoo = tmp_path / "zoo"
    zoo.mkdir()
    monkeypatch.setenv("VGAI_CHECKPOINTS", str(zoo))
    monkeypatch.setattr(Runner, "evaluate_column", lambda self, *a, **k: {})
    key = run_key(*recipe("vis-grnn", "disk", "mountain", "paper", 500))
    run = tmp_path / "runs" / "paper" / key
    run.mkdir(parents=True)
    src = Path(__file__).parents[2] / "checkpoints/experiments/paper/disk-vis-grnn-u500"
    for name in ("config.json", "model.pt"):
        shutil.copy(src / name, run / name)
    table = TABLES["IX"].only("mountain")
    first = Runner("paper", tmp_path / "runs", 500, [1000], rows=["vis-grnn"], ship=True)
    (cell,) = first.run(table)
    shipped = zoo / "experiments" / "paper" / key
    assert first.shipped == [str(shipped)] and cell.checkpoint == str(shipped)
    assert cell.source == f"shipped cell {key}" and not first.trained
    shutil.rmtree(run)
    again = Runner("paper", tmp_path / "runs", 500, [1000], train_rows=(), rows=["vis-grnn"])
    (cell,) = again.run(table)
    assert cell.checkpoint == str(shipped) and "transfer" not in cell.source


def test_a_table_ix_cell_this_call_trains_is_not_listed_as_still_to_train(tmp_path,
                                                                          monkeypatch):
    """The table's "command that trains each cell not trained here" leaves out what the
    call itself trained (training and scoring are not what this checks: the trainer is the
    other tables', and a finished run is copied in where it would train one)."""
    import shutil

    from vgai_train.experiments import to_markdown

    monkeypatch.setenv("VGAI_CHECKPOINTS", str(tmp_path / "zoo"))
    monkeypatch.setattr(Runner, "evaluate_column", lambda self, *a, **k: {})
    src = Path(__file__).parents[2] / "checkpoints/experiments/paper/disk-vis-grnn-u500"

    def finished(self, run, *a, **k):
        run.mkdir(parents=True)
        for name in ("config.json", "model.pt"):
            shutil.copy(src / name, run / name)
        return run

    monkeypatch.setattr(Runner, "train_cell", finished)
    table = TABLES["IX"].only("mountain")
    dry = Runner("paper", tmp_path / "runs", 500, [1000], train_rows=("vis-grnn",),
                 rows=["vis-grnn"], dry_run=True)
    (cell,) = dry.run(table)
    assert cell.command and cell.command.startswith("vgai train --arch vis-grnn")
    (cell,) = Runner("paper", tmp_path / "runs", 500, [1000], train_rows=("vis-grnn",),
                     rows=["vis-grnn"]).run(table)
    assert cell.source.startswith("trained ") and cell.command is None
    assert "not trained here" not in to_markdown(table, "paper", [cell], "vgai experiment IX",
                                                 [1000])


def test_the_image_condition_is_part_of_the_evaluation_cache_key():
    from vgai_agent import zoo
    from vgai_train.experiments import column_flock
    from vgai_train.experiments.eval_cache import eval_key

    ck = str(zoo.shipped()["vis-grnn-disk"])
    flock = column_flock(TABLES["VIII"], "paper", "disk", "noise")
    plain = eval_key(flock, "vis-grnn", ck, [1000])
    assert plain == eval_key(flock, "vis-grnn", ck, [1000], {})  # old keys stay valid
    assert plain != eval_key(flock, "vis-grnn", ck, [1000], {"degrade": "noise"})
    assert eval_key(flock, "vis-grnn", ck, [1000], {"env": "mountain"}) != \
        eval_key(flock, "vis-grnn", ck, [1000], {"degrade": "noise"})


def test_a_vision_cell_renders_as_its_rows_shipped_checkpoint():
    from vgai_agent import zoo
    from vgai_train.experiments import vision_render

    _, train = cell_configs(TABLES["IV"], "paper", "disk", 1.0, "vis-grnn", 500)
    shipped = zoo.read_config(zoo.shipped()["vis-grnn-disk"])["render"]
    assert vision_render(train, "disk") == {k: shipped[k] for k in ("width", "height", "gray")}
    _, train = cell_configs(TABLES["IV"], "paper", "disk", 1.0, "grnn", 500)
    assert vision_render(train, "disk") == {}


def test_a_cnn_dagnn_cell_starts_its_cnn_from_the_columns_cnn_grnn_cell(tmp_path, monkeypatch):
    """The CNN + DAGNN of a column starts its CNN from the CNN + GRNN cell of the same column
    (shipped here), and that CNN fits the cell's policy; with no such cell, and none it may
    train, the cell stays empty and says what it needs."""
    import dataclasses
    from pathlib import Path

    from vgai_agent.models.policy import build_policy
    from vgai_train.trainer import load_frontend

    t = TABLES["II"]
    runner = Runner("paper", tmp_path, 500, [1000], dry_run=True)
    _, train = cell_configs(t, "paper", "knn", 1, "vis-dagnn", 500)
    assert not train.init_cnn
    warm, why = runner.cnn_warm_start(t, "knn", 1, train)
    assert why == "" and Path(warm.init_cnn).parts[-2:] == ("knn-vis-grnn-taps2-u500",
                                                           "model.pt")
    assert warm == dataclasses.replace(train, init_cnn=warm.init_cnn)
    policy = build_policy(warm.arch, warm.model_dict(), (36, 256))
    load_frontend(policy, Path(warm.init_cnn))  # raises if the CNN does not fit
    one = dataclasses.replace(t, values=(1,), paper={
        c: {r: (v[0],) for r, v in rows.items()} for c, rows in t.paper.items()})
    dry = Runner("paper", tmp_path, 500, [1000], rows=["vis-dagnn"], comms=["knn"],
                 train_rows=("vis-dagnn",), dry_run=True)
    (cell,) = dry.run(one)
    assert cell.source.startswith("would train") and cell.cnn_from == warm.init_cnn
    monkeypatch.setenv("VGAI_CHECKPOINTS", str(tmp_path / "empty"))
    same, why = runner.cnn_warm_start(t, "knn", 1, train)
    assert same == train and "VGAI (CNN + GRNN) cell first" in why
    (cell,) = dry.run(one)
    assert cell.source == why and not any(tmp_path.rglob("model.pt"))


def test_a_row_whose_columns_differ_in_training_names_each_column():
    """The training column of a row trained differently per column says which column is
    which, in column order (not an unordered list of labels)."""
    from vgai_train.experiments import Cell, to_markdown

    t = TABLES["IX"]
    ours = {"normalized_mean": 19.5, "normalized_std": 1.4}
    cells = [Cell("vgg-grnn", "disk", "plain", ours, 2.23, "trained runs/x", 250, "runs/x"),
             Cell("vgg-grnn", "disk", "mountain", None, "> 4", "not trained (budget)")]
    md = to_markdown(t, "paper", cells, "vgai experiment IX", [1000])
    row = next(line for line in md.splitlines() if line.startswith("| VGAI (VGG + GRNN)"))
    assert row.endswith("| plain sky: trained here, 250 updates/phase; mountain landscape: "
                        "not trained (budget) |"), row
    same = [Cell("vgg-grnn", "disk", v, ours, 2.23, "trained runs/x", 250, "runs/x")
            for v in t.values]
    md = to_markdown(t, "paper", same, "vgai experiment IX", [1000])
    assert "| trained here, 250 updates/phase |" in md


def test_image_tables_score_their_reference_rows_once_without_rendering(tmp_path):
    """The position-based and perfect-state rows of Tables VIII and IX see no images: each is
    scored once, on the setting's default cell, and the same number stands in every column
    (a runner that rendered them per column would cache one score per condition)."""
    runner = Runner("paper", tmp_path, 500, [1000], rows=["local", "grnn"], train_rows=())
    cells = runner.run(TABLES["IX"])
    assert {(c.row, c.value) for c in cells} == {
        (r, v) for r in ("local", "grnn") for v in TABLES["IX"].values}
    for row in ("local", "grnn"):
        got = {c.value: c.ours["normalized_mean"] for c in cells if c.row == row}
        assert len(set(got.values())) == 1 and next(iter(got.values())) > 0, got
    grnn = next(c for c in cells if c.row == "grnn")
    assert grnn.source == "shipped grnn-disk" and grnn.budget == 2000
    assert len(list((tmp_path / "paper" / "eval").iterdir())) == 2  # one per row
    ours = {c.row: c.ours for c in cells}
    again = Runner("paper", tmp_path, 500, [1000], rows=["local", "grnn"], train_rows=())
    viii = again.run(TABLES["VIII"])
    assert len(viii) == 8 and all(c.ours == ours[c.row] for c in viii)
    assert len(list((tmp_path / "paper" / "eval").iterdir())) == 2  # Table VIII: cached


def test_paper_trained_vision_checkpoints_do_not_stand_in_for_the_published_code_setting(
        tmp_path):
    """The shipped vis-* checkpoints are trained in the paper setting; in the published
    code's setting they are not Table VIII's rows nor Table IX's plain-sky DroNet cells,
    while that setting's perfect-state cells are found as Tables II-VII find them."""
    viii = Runner("published-code", tmp_path, 500, [1000], dry_run=True).run(TABLES["VIII"])
    for c in viii:
        if is_vision(c.row):
            assert c.checkpoint is None and "not shipped for this setting" in c.source
    grnn = {c.source for c in viii if c.row == "grnn"}
    assert grnn == {"shipped cell disk-grnn-u500"}
    ix = {(c.row, c.value): c for c in Runner("published-code", tmp_path, 500, [1000],
                                               dry_run=True).run(TABLES["IX"])}
    for row in ("vis-grnn", "vis-dagnn"):
        for env in ("plain", "mountain"):
            c = ix[row, env]
            assert c.checkpoint is None and c.source == "not trained (budget)", c.source
            assert "--dynamics published-code" in c.command
    paper = {(c.row, c.value): c for c in Runner("paper", tmp_path, 500, [1000],
                                                  dry_run=True).run(TABLES["IX"])}
    assert paper["vis-grnn", "plain"].source == "shipped vis-grnn-disk"


def test_a_short_cnn_dagnn_run_can_start_from_the_full_budget_cnn_grnn(tmp_path):
    """``cnn_budget`` picks the budget of the CNN + GRNN cell whose CNN a CNN + DAGNN cell
    starts from, independently of the DAGNN's own ``budget`` (Tables II-VI and IX); without
    it the two are the same, and a budget below 1 is refused."""
    from vgai_train.experiments import Cell, to_markdown
    from vgai_world.core.config import ConfigError

    ix = TABLES["IX"]
    short = {(c.row, c.value): c for c in Runner(
        "paper", tmp_path, 250, [1000], rows=["vgg-dagnn"], dry_run=True).run(ix)}
    mixed = {(c.row, c.value): c for c in Runner(
        "paper", tmp_path, 250, [1000], rows=["vgg-dagnn"], dry_run=True,
        cnn_budget=500).run(ix)}
    for env in ix.values:
        assert "--updates 250" in short["vgg-dagnn", env].command
        assert "--updates 250" in mixed["vgg-dagnn", env].command
        assert f"disk-vis-grnn-vgg-{env}-u250/model.pt" in short["vgg-dagnn", env].command
        assert f"disk-vis-grnn-vgg-{env}-u500/model.pt" in mixed["vgg-dagnn", env].command
    # the plain-sky u500 VGG + GRNN is shipped; the u250 one is not
    assert "--init-cnn checkpoints/experiments/paper/disk-vis-grnn-vgg-plain-u500" in \
        mixed["vgg-dagnn", "plain"].command

    ii = TABLES["II"]
    _, train = cell_configs(ii, "paper", "knn", 1, "vis-dagnn", 250)
    warm, why = Runner("paper", tmp_path, 250, [1000], dry_run=True,
                       cnn_budget=500).cnn_warm_start(ii, "knn", 1, train)
    assert why == "" and Path(warm.init_cnn).parts[-2] == "knn-vis-grnn-taps2-u500"
    assert warm.updates == 250

    # the training column says when the CNN came from a run of another budget
    src = tmp_path / "grnn-u500"
    src.mkdir()
    (src / "config.json").write_text('{"train": {"updates": 500}}')
    cell = Cell("vgg-dagnn", "disk", "plain", {"normalized_mean": 3.0, "normalized_std": 0.5},
                2.29, "trained runs/x", 250, "runs/x", cnn_from=str(src / "model.pt"))
    md = to_markdown(ix.only("plain"), "paper", [cell], "vgai experiment IX", [1000])
    assert "trained here, CNN from VGAI (VGG + GRNN) at 500 updates/phase, 250 updates/phase" \
        in md
    with pytest.raises(ConfigError, match="cnn_budget=0"):
        Runner("paper", tmp_path, 250, [1000], cnn_budget=0)


def test_training_seeds_are_runs_of_their_own_and_the_cell_reports_their_spread(tmp_path):
    """--train-seeds 0,1: two real runs of the cell (the seed-0 one under the table's usual
    name), both scored; the cell gives the mean of their means, their std and the episodes'
    spread; a second call trains and scores nothing and reports the same."""
    import dataclasses

    import torch

    from vgai_train.experiments import to_json, to_markdown

    t = TABLES["V"]
    one = dataclasses.replace(t, values=(1.0,), paper={"disk": {r: (None,) for r in t.rows}})
    runner = Runner("paper", tmp_path, 2, [1000, 1001], rows=["grnn"], comms=["disk"],
                    train_seeds=[0, 1])
    (cell,) = runner.run(one)
    root = tmp_path / "paper"
    assert sorted(Path(r).name for r, _ in runner.trained) == [
        "disk-grnn-radius1-u2", "disk-grnn-radius1-u2-seed1"]
    a = torch.load(root / "disk-grnn-radius1-u2" / "model.pt")
    b = torch.load(root / "disk-grnn-radius1-u2-seed1" / "model.pt")
    assert any(not torch.equal(a[k], b[k]) for k in a)  # the seed decides the init
    assert [e["seed"] for e in cell.per_seed] == [0, 1]
    means = [e["ours"]["normalized_mean"] for e in cell.per_seed]
    assert means[0] != means[1]
    assert cell.ours["train_seeds"] == 2 and cell.ours["seed_means"] == means
    assert cell.ours["normalized_mean"] == pytest.approx(sum(means) / 2)
    assert cell.ours["seed_std"] == pytest.approx(abs(means[0] - means[1]) / 2 ** 0.5)
    assert cell.ours["normalized_std"] == pytest.approx(
        sum(e["ours"]["normalized_std"] for e in cell.per_seed) / 2)
    md = to_markdown(one, "paper", [cell], "vgai experiment V", [1000, 1001])
    assert f"{cell.ours['normalized_mean']:.2f} ± {cell.ours['seed_std']:.2f} [2 seeds;" in md
    assert "2 training seeds" in md
    doc = to_json(one, "paper", [cell], "cmd", [1000, 1001], 2)
    assert doc["cells"][0]["ours"]["train_seeds"] == 2
    again = Runner("paper", tmp_path, 2, [1000, 1001], rows=["grnn"], comms=["disk"],
                   train_seeds=[0, 1])
    (cell2,) = again.run(one)
    assert not again.trained and cell2.ours == cell.ours


def test_a_recipe_changes_only_the_vision_cells_and_names_their_runs(tmp_path):
    """--recipe cosine: a vision cell's config takes the recipe and its run folder the name;
    its CNN + DAGNN still starts from the column's paper-recipe CNN + GRNN cell (one shared
    front-end); a perfect-state cell is the paper's whatever the recipe."""
    import dataclasses

    from vgai_world.core.config import ConfigError

    t = TABLES["II"]
    one = dataclasses.replace(t, values=(1,), paper={
        c: {r: (v[0],) for r, v in rows.items()} for c, rows in t.paper.items()})
    dry = Runner("paper", tmp_path, 500, [1000], rows=["grnn", "vis-grnn", "vis-dagnn"],
                 comms=["knn"], train_rows=("grnn", "vis-dagnn", "vis-grnn"), dry_run=True,
                 recipe="cosine", train_seeds=[0, 2])
    cells = {c.row: c for c in dry.run(one)}
    assert cells["grnn"].source.endswith("knn-grnn-taps2-u500")
    assert [e["source"].split("/")[-1] for e in cells["vis-grnn"].per_seed] == [
        "knn-vis-grnn-taps2-u500-cosine", "knn-vis-grnn-taps2-u500-cosine-seed2"]
    assert cells["vis-dagnn"].source.endswith("knn-vis-dagnn-taps2-u500-cosine")
    assert Path(cells["vis-dagnn"].cnn_from).parts[-2] == "knn-vis-grnn-taps2-u500"
    _, train = cell_configs(t, "paper", "knn", 1, "vis-grnn", 500)
    (_, cos), = dry.seed_variants(*cell_configs(t, "paper", "knn", 1, "vis-grnn", 500))[:1]
    assert (cos.lr_schedule, cos.warmup) == ("cosine", 50)
    assert cos == dataclasses.replace(train, lr_schedule="cosine", warmup=50)
    with pytest.raises(ConfigError, match="recipe 'fast'"):
        Runner("paper", tmp_path, 500, [1000], recipe="fast")
    with pytest.raises(ConfigError, match="train_seeds"):
        Runner("paper", tmp_path, 500, [1000], train_seeds=[])


def test_the_seeds_of_a_shipped_cell_retrain_its_own_recipe():
    """The default column's CNN + GRNN is the shipped vis-grnn-disk (1000 + 500 updates, the
    training seed validation chose: 1): every seed of the cell is that config at its seed,
    not the table's 500 + 500; the shipped seed is the checkpoint, seed 0 the shipped cell it
    was before, and a CNN + DAGNN's CNN still starts from seed 0."""
    import dataclasses

    from vgai_agent import zoo
    from vgai_train.config import TrainConfig
    from vgai_train.experiments.shipped import shipped_cell

    flock, train = cell_configs(TABLES["II"], "paper", "disk", 3, "vis-grnn", 500)
    runner = Runner("paper", Path("unused"), 500, [1000], train_seeds=[0, 1, 2])
    (s0, t0), (s1, t1), (s2, t2) = runner.seed_variants(flock, train)
    own = TrainConfig.from_dict(zoo.read_config(zoo.shipped()["vis-grnn-disk"])["train"])
    assert own.seed == 1 and (s0, s1, s2) == (0, 1, 2)
    assert all((t.updates, t.dagger_updates) == (1000, 500) for t in (t0, t1, t2))
    assert t2 == dataclasses.replace(own, seed=2, threads=1, eval_seeds=0)
    assert shipped_match(flock, t1).name == "vis-grnn-disk"
    assert shipped_match(flock, t0) is None and shipped_match(flock, t2) is None
    assert shipped_match(flock, t0, any_seed=True).name == "vis-grnn-disk"
    assert cell_key(flock, t0) == "disk-vis-grnn-u1000"
    assert cell_key(flock, t2) == "disk-vis-grnn-u1000-seed2"
    assert runner.weights(flock, t0)[0] == shipped_cell("paper", "disk-vis-grnn-u1000")
    _, dag = cell_configs(TABLES["II"], "paper", "disk", 3, "vis-dagnn", 500)
    warm, why = runner.cnn_warm_start(TABLES["II"], "disk", 3, dag)
    assert not why and Path(warm.init_cnn).parts[-2] == "disk-vis-grnn-u1000"


def test_the_pretrained_recipe_starts_every_fitting_cell_from_the_shared_front_end(
        tmp_path, monkeypatch):
    """Under --recipe pretrained a default-column vision cell (F = 24) starts its CNN from
    the zoo's frontends/dronet-f24, whichever its row; a cell it does not fit (F = 12) starts
    as the paper recipe's (its column's CNN + GRNN); no front-end in the zoo: a clear error."""
    import shutil

    from vgai_train.recipes import RECIPES
    from vgai_world.core.config import ConfigError

    fe = tmp_path / "zoo" / "frontends" / "dronet-f24"
    fe.mkdir(parents=True)
    for f in ("config.json", "model.pt"):
        shutil.copy(Path("checkpoints/vis-grnn-disk") / f, fe / f)
    monkeypatch.setenv("VGAI_CHECKPOINTS", f"{tmp_path / 'zoo'}:checkpoints")
    dry = Runner("paper", tmp_path, 500, [1000], rows=["vis-grnn", "vis-dagnn"],
                 comms=["disk"], train_rows=("vis-dagnn", "vis-grnn"), dry_run=True,
                 recipe="pretrained")
    cells = {c.row: c for c in dry.run(TABLES["II"].only("3"))}
    for row in ("vis-grnn", "vis-dagnn"):
        assert Path(cells[row].cnn_from) == fe / "model.pt"
        assert cells[row].source.endswith(f"disk-{row}-u500-pretrained")
    (f12,) = Runner("paper", tmp_path, 500, [1000], rows=["vis-dagnn"], comms=["disk"],
                    train_rows=("vis-dagnn",), dry_run=True,
                    recipe="pretrained").run(TABLES["III"].only("12"))
    assert Path(f12.cnn_from).parts[-2] == "disk-vis-grnn-features12-u500"
    monkeypatch.setenv("VGAI_CHECKPOINTS", "checkpoints-none")
    _, train = cell_configs(TABLES["II"], "paper", "disk", 3, "vis-grnn", 500)
    with pytest.raises(ConfigError, match="front-end 'dronet-f24'.*README"):
        RECIPES["pretrained"].frontend_for(train, {"width": 64, "height": 36, "gray": True})


def test_the_curriculum_recipe_starts_each_v_init_from_the_stage_below(tmp_path, monkeypatch):
    """--recipe pretrained-curriculum: Table IV's v_init = 1 cell is the pretrained recipe's own
    run (the shipped cell, no second training), v_init = 2 starts its whole policy from it,
    v_init = 3 waits for the v_init = 2 stage and, once that exists, starts from it; in the
    shipped zoo both stages are cells, found without training."""
    import shutil

    from vgai_train.experiments import to_markdown

    def run():
        return {c.value: c for c in Runner(
            "paper", tmp_path, 500, [1000], rows=["vis-grnn"], comms=["disk"],
            train_rows=("vis-grnn",), dry_run=True,
            recipe="pretrained-curriculum").run(TABLES["IV"])}

    real = Path("checkpoints/experiments/paper")
    zoo_dir = tmp_path / "zoo"  # the front-end, the v_init = 1 cell and the row's render only
    shutil.copytree("checkpoints/frontends/dronet-f24", zoo_dir / "frontends" / "dronet-f24")
    shutil.copytree("checkpoints/vis-grnn-disk", zoo_dir / "vis-grnn-disk")
    v1_cell = zoo_dir / "experiments" / "paper" / "disk-vis-grnn-v_init1-u500-pretrained"
    shutil.copytree(real / v1_cell.name, v1_cell)
    monkeypatch.setenv("VGAI_CHECKPOINTS", str(zoo_dir))
    cells = run()
    assert cells[1.0].source == f"shipped cell {v1_cell.name}"
    assert cells[1.0].policy_from is None and Path(cells[1.0].cnn_from).parts[-2] == "dronet-f24"
    assert cells[2.0].source.endswith("disk-vis-grnn-v_init2-u500-pretrained-curriculum")
    assert cells[2.0].source.startswith("would train")
    assert Path(cells[2.0].policy_from).resolve() == (v1_cell / "model.pt").resolve()
    assert cells[3.0].source.startswith(
        "not trained (needs its v_init = 2 stage disk-vis-grnn-v_init2-u500-pretrained-curriculum")
    assert cells[3.0].checkpoint is None
    # the v_init = 2 stage trained (real weights standing in for its run): v_init = 3 starts there
    stage = tmp_path / "paper" / "disk-vis-grnn-v_init2-u500-pretrained-curriculum"
    shutil.copytree(v1_cell, stage)
    cells = run()
    assert cells[2.0].source == f"trained {stage}" and cells[2.0].policy_from is not None
    assert Path(cells[3.0].policy_from).resolve() == (stage / "model.pt").resolve()
    assert cells[3.0].source.endswith("disk-vis-grnn-u500-pretrained-curriculum")
    md = to_markdown(TABLES["IV"], "paper", list(cells.values()), "cmd", [1000])
    assert f"started from {v1_cell.name}" in md
    shutil.rmtree(stage)
    monkeypatch.setenv("VGAI_CHECKPOINTS", "checkpoints")
    cells = run()
    assert [cells[v].source for v in (2.0, 3.0)] == [
        "shipped cell disk-vis-grnn-v_init2-u500-pretrained-curriculum",
        "shipped cell disk-vis-grnn-u500-pretrained-curriculum"]
    assert Path(cells[3.0].policy_from).parts[-2] == cells[2.0].source.split()[-1]


def test_the_seeds_of_a_shipped_cell_start_from_the_zoo_when_its_start_run_is_gone(caplog):
    """vis-dagnn-disk's seed 0 (privileged recipe; the shipped cell
    disk-vis-dagnn-features6-u1000 since validation shipped seed 2) started its GNN from a
    runs/dagnn-disk that no longer exists: its other training seeds start from the shipped
    dagnn-disk, the same run; a start with no shipped twin stays as it is, with a warning
    (training from it then fails on the missing file)."""
    import dataclasses
    import logging

    from vgai_train.config import TrainConfig
    from vgai_train.experiments.cell_runs import starts_in_zoo
    from vgai_train.experiments.shipped import shipped_cell

    flock, train = cell_configs(TABLES["III"], "paper", "disk", 6, "vis-dagnn", 500)
    runner = Runner("paper", Path("unused"), 500, [1000], train_seeds=[0, 1])
    (_, t0), (_, t1) = runner.seed_variants(flock, train)
    from vgai_agent import zoo

    assert shipped_match(flock, t0, any_seed=True).name == "vis-dagnn-disk"
    seed0 = shipped_cell("paper", "disk-vis-dagnn-features6-u1000")
    own = TrainConfig.from_dict(zoo.read_config(seed0)["train"])
    assert own.seed == 0 and not Path(own.init_gnn).is_file()
    assert Path(own.init_gnn).parent.name == "dagnn-disk"
    assert starts_in_zoo(own) == {"init_gnn": "checkpoints/dagnn-disk/model.pt"}
    assert t1.init_gnn == "checkpoints/dagnn-disk/model.pt" and Path(t1.init_gnn).is_file()
    assert (t1.aux_state, t1.features, t1.seed) == (t0.aux_state, t0.features, 1)
    gone = dataclasses.replace(t0, init_cnn="/nowhere/vis-nothing/model.pt")
    with caplog.at_level(logging.WARNING, logger="vgai_train.experiments.cell_runs"):
        assert starts_in_zoo(gone) == {}  # it stays: scoring needs no start weights
    assert "the zoo has no vis-nothing" in caplog.text


def test_image_table_cells_of_a_shipped_checkpoint_score_its_recorded_training_seeds(tmp_path):
    """--train-seeds on Table VIII: a shipped row is scored at each seed its card records,
    each seed's weights in the zoo (vis-grnn-disk ships seed 1; seeds 0 and 2 are cells);
    a row whose card records one seed says which seeds it lacks; the cell combines the
    scored seeds, the shipped one under the row's own name (evaluated once)."""
    from vgai_train.experiments.image_tables import ImageCells
    from vgai_train.experiments.shipped import seed_checkpoints

    runner = Runner("paper", tmp_path, 500, [1000], dry_run=True, comms=["disk"],
                    rows=["vis-grnn", "vis-dagnn"], train_seeds=[0, 1, 2])
    cells = {(c.row, c.value): c for c in runner.run(TABLES["VIII"])}
    grnn = cells["vis-grnn", "noise"]
    assert [(e["seed"], e["checkpoint"]) for e in grnn.per_seed] == [
        (0, "checkpoints/experiments/paper/disk-vis-grnn-u1000"),
        (1, "checkpoints/vis-grnn-disk"),
        (2, "checkpoints/experiments/paper/disk-vis-grnn-u1000-seed2")]
    dagnn = cells["vis-dagnn", "noise"]
    have = seed_checkpoints(Path("checkpoints/vis-dagnn-disk"), "paper")
    for e in dagnn.per_seed:
        if have.get(e["seed"]) is None:
            assert e["checkpoint"] is None and "vis-dagnn-disk" in e["source"]

    strategy = ImageCells(runner, TABLES["VIII"])
    got = {"vis-grnn": {"normalized_mean": 3.0, "normalized_std": 0.5},
           "vis-grnn@seed0": {"normalized_mean": 2.0, "normalized_std": 0.3},
           "vis-grnn@seed2": {"normalized_mean": 4.0, "normalized_std": 0.7}}
    for e in grnn.per_seed:
        e.pop("ours", None)
        e["name"] = "vis-grnn" if e["seed"] == 1 else f"vis-grnn@seed{e['seed']}"
    strategy.finish(grnn, got)
    assert grnn.ours["train_seeds"] == 3 and grnn.ours["seed_means"] == [2.0, 3.0, 4.0]
    assert grnn.ours["seed_std"] == pytest.approx(1.0)
    assert grnn.ours["normalized_std"] == pytest.approx(0.5)


def test_a_card_without_its_seed_runs_on_this_machine_finds_them_in_the_zoo(tmp_path):
    import json
    import shutil

    from vgai_train.experiments.shipped import seed_checkpoints

    ckpt = tmp_path / "vis-grnn-disk"
    shutil.copytree("checkpoints/vis-grnn-disk", ckpt)
    card = json.loads((ckpt / "card.json").read_text())
    card["train_seeds"]["runs"] = ["/nowhere/disk-vis-grnn-u1000-seed1",
                                   "/nowhere/disk-vis-grnn-u1000",
                                   "/nowhere/not-shipped-seed2"]
    (ckpt / "card.json").write_text(json.dumps(card))
    got = seed_checkpoints(ckpt, "paper")
    assert got[1] == ckpt  # the seed it shipped
    assert got[0] is not None and got[0].name == "disk-vis-grnn-u1000"  # its shipped cell
    assert got[2] is None
    del card["train_seeds"]
    (ckpt / "card.json").write_text(json.dumps(card))
    assert seed_checkpoints(ckpt, "paper") == {1: ckpt}


def test_a_vision_cell_asked_for_more_updates_than_the_shipped_run_is_another_run():
    """vis-dagnn-disk-data shipped pretrained-data at 500 updates per phase; the same cell at
    --budget 1000 once resolved to it, and `vgai experiment` trained nothing. At the shipped
    budget or below, the checkpoint still stands in (a shipped run is its cell's full one)."""
    import dataclasses

    from vgai_train.experiments.cells import relative_path, vision_render
    from vgai_train.recipes import RECIPES

    recipe = RECIPES["pretrained-data"]
    found = {}
    for budget in (250, 500, 1000):
        flock, base = cell_configs(TABLES["II"], "paper", "disk", 3, "vis-dagnn", budget)
        train = recipe.apply(base)
        fe = recipe.frontend_for(train, vision_render(train, "disk"))
        train = dataclasses.replace(train, init_cnn=relative_path(fe))
        found[budget] = shipped_match(flock, train)
    assert found[500] is not None and found[500].name == "vis-dagnn-disk-data"
    assert found[250] == found[500]
    assert found[1000] is None


def test_table_ix_runs_of_a_recipe_have_one_run_per_training_seed(tmp_path):
    """--train-seeds on Table IX's swapped front-ends: seed 0 is the cell the table always
    had (its name and seed unchanged, though the shipped recipe it copies ships seed 1),
    every other seed a run of its own that trains at that seed only; a VGG + DAGNN seed
    starts from seed 0's VGG + GRNN CNN; the plain-trained DroNet checkpoint tested in the
    mountains (the transfer) is not retrained per seed: its seeds are the checkpoint's."""
    from vgai_train.experiments.cells import relative_path
    from vgai_train.experiments.image_tables import _weights

    runner = Runner("paper", tmp_path, 500, [1000], dry_run=True, comms=["disk"],
                    rows=["det-grnn", "vgg-dagnn", "vis-grnn", "vis-dagnn"],
                    train_rows=("vis-grnn",), train_seeds=[0, 1, 2])
    cells = {(c.row, c.value): c for c in runner.run(TABLES["IX"])}
    det = cells["det-grnn", "plain"]
    assert det.checkpoint.endswith("checkpoints/experiments/paper/"
                                   "disk-vis-grnn-detector-plain-u500")
    assert [e["seed"] for e in det.per_seed] == [0, 1, 2]
    assert det.per_seed[0]["checkpoint"] == relative_path(Path(det.checkpoint))
    for e in det.per_seed[1:]:  # a run of its own: to train, or shipped once trained
        run = tmp_path / "paper" / f"disk-vis-grnn-detector-plain-u500-seed{e['seed']}"
        assert e["source"] in (f"would train {run}", f"shipped cell {run.name}")
    mountain = cells["vis-grnn", "mountain"]  # the DroNet row's own run in the mountains
    assert mountain.source == "shipped cell disk-vis-grnn-dronet-mountain-u500"
    assert mountain.per_seed[2]["source"].endswith("disk-vis-grnn-dronet-mountain-u500-seed2")
    transfer = cells["vis-dagnn", "mountain"]  # no run of its own: the plain-trained one
    assert "transfer" in transfer.source
    assert not any("would train" in e["source"] for e in transfer.per_seed)

    _, _, _, command = _weights(runner, TABLES["IX"], "vgg-dagnn", "disk", "plain", seed=2)
    assert command.endswith("disk-vis-dagnn-vgg-plain-u500-seed2")
    assert "--seed 2" in command.split(" --out")[0]
    assert ("--init-cnn checkpoints/experiments/paper/disk-vis-grnn-vgg-plain-u500/model.pt"
            in command)
    _, _, _, command0 = _weights(runner, TABLES["IX"], "vgg-dagnn", "disk", "plain")
    assert "--seed" not in command0
