"""Bad configuration values give clear errors that say how to fix them."""

import json
import re
import subprocess
import sys

import pytest

from vgai_agent.registry import make_controller
from vgai_world.core.config import ConfigError, FlockConfig


@pytest.mark.parametrize(
    "kwargs, match",
    [
        (dict(n=1), "at least 2 agents"),
        (dict(radius=-1.0), "disk radius must be positive"),
        (dict(comm="knn", k_nn=10, n=10), "pass --k-nn below 10"),
        (dict(comm="wifi"), "unknown topology"),
        (dict(rho=0.0), "cut-off must be positive"),
        (dict(loss=1.0), "packet-loss probability"),
        (dict(steps=0), "at least 1 step"),
        (dict(potential="nope"), "paper"),
    ],
)
def test_bad_values_are_rejected(kwargs, match):
    with pytest.raises(ConfigError, match=match):
        FlockConfig(**kwargs)


def test_unknown_keys_and_controllers_are_rejected():
    with pytest.raises(ConfigError, match="unknown config keys"):
        FlockConfig.from_dict({"n": 5, "radious": 1.0})
    with pytest.raises(ConfigError, match="unknown controller 'magic'.*centralized"):
        make_controller("magic", FlockConfig())


def _vgai(*args):
    return subprocess.run([sys.executable, "-m", "vgai", *args], capture_output=True,
                          text=True, timeout=120)


def test_cli_reports_bad_config_with_exit_code_2():
    r = _vgai("eval", "--n", "1", "--seeds", "0:1")
    assert r.returncode == 2 and "at least 2 agents" in r.stderr
    r = _vgai("eval", "--controller", "nope", "--seeds", "0:1")
    assert r.returncode == 2 and "unknown controller" in r.stderr


def test_cli_eval_json_normalizes_to_the_centralized_expert():
    r = _vgai("eval", "--controller", "centralized,local", "--n", "12", "--steps", "30",
              "--seeds", "0:3", "--json")
    assert r.returncode == 0, r.stderr
    doc = json.loads(r.stdout)
    cen = doc["controllers"]["centralized"]["per_seed"]
    loc = doc["controllers"]["local"]["per_seed"]
    assert [s["normalized"] for s in cen] == [1.0, 1.0, 1.0]
    assert [s["seed"] for s in loc] == [0, 1, 2]
    assert all(s["normalized"] > 1.0 for s in loc)
    assert doc["config"]["n"] == 12


def test_config_values_of_the_wrong_type_are_refused_by_name():
    """A config file's "no" or 1 never turns a model on, and a string is not a number."""
    from vgai_train.config import TrainConfig

    for data, why in (({"link_model": {"delay": {"enabled": "no"}}}, "delay.enabled='no'"),
                      ({"link_model": {"pathloss": {"enabled": 1}}}, "pathloss.enabled=1"),
                      ({"link_model": {"bitrate_bps": "fast"}}, "link_model.bitrate_bps"),
                      ({"radius": "1.5"}, "radius='1.5': use a number"),
                      ({"n": 8.0}, "n=8.0: use an integer")):
        with pytest.raises(ConfigError, match=re.escape(why)):
            FlockConfig.from_dict(data)
    with pytest.raises(ConfigError, match=re.escape("feature_norm='yes': use true or false")):
        TrainConfig(feature_norm="yes")
    assert FlockConfig.from_dict({"radius": 2, "v_init": 1}).radius == 2  # an int is a number
