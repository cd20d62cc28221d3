"""An agent process loads neither MuJoCo nor scipy: the agent host, the `vgai agent` command
and the controllers it builds import only the core's contracts and the runtime's wire."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

from vgai_train.checkpoint import untrained_checkpoint

ENGINES = ("mujoco", "scipy")

# Imports the host and command modules, builds the local and a learned (DAGNN) controller
# through the registry as `vgai agent` does, steps one agent of each with a neighbour's
# message, and reports which engines ended up loaded.
PROBE = f"ENGINES = {ENGINES!r}\n" + """
import json, sys
from pathlib import Path
import numpy as np
import vgai_agent.node, vgai.commands.agent_cmd
from vgai_agent.registry import make_controller
from vgai_world.core.config import FlockConfig
from vgai_world.core.controller import AgentObs, Message
cfg = FlockConfig(n=4)
steps = []
for name, ckpt in (("local", None), ("dagnn", Path(sys.argv[1]))):
    agent = make_controller(name, cfg, checkpoint=ckpt).agent_policy(0)
    agent.reset()
    _, out = agent.step(AgentObs(0, 0, np.zeros(2), np.zeros(2)), [])
    u, _ = agent.step(AgentObs(1, 0, np.zeros(2), np.ones(2)), [Message(1, 0, out)])
    steps.append(bool(np.isfinite(u).all()))
print(json.dumps({"loaded": [m for m in ENGINES if m in sys.modules], "finite": steps}))
"""


def test_agent_process_imports_neither_mujoco_nor_scipy(tmp_path: Path) -> None:
    ckpt = untrained_checkpoint("dagnn", tmp_path / "dagnn")
    r = subprocess.run([sys.executable, "-c", PROBE, str(ckpt)], capture_output=True,
                       text=True, timeout=120)
    assert r.returncode == 0, r.stderr
    report = json.loads(r.stdout.strip().splitlines()[-1])
    assert report["loaded"] == [], f"agent process loaded {report['loaded']}"
    assert report["finite"] == [True, True]
