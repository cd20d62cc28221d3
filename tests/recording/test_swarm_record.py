"""Issue 6's "done when": `vgai swarm ... --record`, then `vgai viz` and
`vgai replay --replace world --check` on what it wrote."""

from __future__ import annotations

from recording_harness import vgai


def test_swarm_record_then_viz_and_replay_check(tmp_path):
    r = vgai("swarm", "--n", "4", "--controller", "local", "--steps", "20", "--run", "done",
             "--record", cwd=tmp_path, timeout=300)
    assert r.returncode == 0, r.stdout[-2000:] + r.stderr[-2000:]
    mcap = tmp_path / "recordings" / "done" / "run.mcap"
    assert mcap.is_file(), r.stdout + r.stderr
    r = vgai("viz", str(mcap), "--out", str(tmp_path / "run.rrd"), "--png",
             str(tmp_path / "run.png"), cwd=tmp_path)
    assert r.returncode == 0, r.stderr
    r = vgai("replay", str(mcap), "--replace", "world", "--check", cwd=tmp_path)
    assert r.returncode == 0 and "passed: 80 actions over 20 steps" in r.stdout, \
        r.stdout + r.stderr
