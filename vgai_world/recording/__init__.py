"""MCAP recordings of distributed runs: the recording contract, writer, reader, recorder, replay.

Contract (docs/RECORDING.md has the long form):

- File: ``recordings/<run>/run.mcap``, MCAP profile ``vgai``, zstd-compressed chunks of at most
  1 MiB, flushed at least every 0.5 s, so a crash loses at most the last half second.
- Channels: one per Zenoh key, topic = the key (``vgai/@v1/<run>/agent/3/obs``, ...), message
  encoding ``json``, schema encoding ``jsonschema``, schema name ``vgai.<type>`` (obs, inbox,
  action, outbox, state, links, end; see ``codec``). Camera strips of an ``obs`` go to the
  sibling channel ``<key>/image`` as ``foxglove.RawImage``. The recorder adds
  ``vgai/@v1/<run>/recorder/summary`` (what it received vs what the world reports) and, if any
  payload failed to decode, ``vgai/@v1/<run>/recorder/malformed`` (its first 4 KiB base64,
  its length and sha256).
- Foxglove channels (``foxglove``): ``/tf`` (FrameTransforms), ``/swarm/drones``,
  ``/swarm/links``, ``/swarm/link_radius`` (SceneUpdate), ``/agent_<i>/<camera>/calibration``
  (CameraCalibration), ``/swarm/metrics`` and ``/run/counters`` (flat numbers), derived from the
  vgai documents; readers and replay ignore them.
- Timing: ``log_time`` = the run's start (UNIX ns, on the world's clock) + t x T_s, so a player
  at 1x shows the run in real time (``--log-time sim``: t x T_s from 0); the ``end`` message
  sits at T x T_s; ``publish_time`` = the sender's Zenoh timestamp (UNIX ns); ``sequence`` =
  per-channel count from 0 (or the sender's own, if it attaches one).
- Metadata: one ``vgai.run`` {run, config (resolved FlockConfig JSON), full, log_time,
  start_ns}; ``vgai.recorder`` {received, expected, reported} at the end.
- Exactness: every document carries ``_arrays`` (dtype, shape) so ``codec.to_wire`` rebuilds
  the original payload byte for byte; replay republishes those bytes.
"""

from vgai_world.recording.reader import Recorded, Recording, RunData, load_run, read_recording
from vgai_world.recording.writer import RunWriter

__all__ = ["Recorded", "Recording", "RunData", "RunWriter", "load_run", "read_recording"]
