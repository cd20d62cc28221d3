"""The pure core of the flocking problem: config, constants, eq. (1) (``dynamics`` and the MuJoCo
``physics``), initial states, link models, the expert (eqs. 3-4), the cost (eq. 2), the
controller contract, the radio, the step loop and the in-process drivers.

Core imports nothing of ours outside ``vgai_world.core``. Names are loaded on first use, so
``from vgai_world.core.controller import Message`` loads neither MuJoCo nor scipy (the agent
host relies on it). The step loop is ``vgai_world.core.episode.Episode``, driven by
``core.rollout.rollout`` (batched controllers) and ``core.bus.run_agents`` (per-agent policies
over the radio).
"""

from vgai_world.core.exports import lazy_exports

_EXPORTS = {
    "ConfigError": "config", "FlockConfig": "config",
    "ALTITUDE": "constants", "DRONE_MASS": "constants", "T_S": "constants", "U_MAX": "constants",
    "AgentObs": "controller", "AgentPolicy": "controller", "Controller": "controller",
    "Message": "controller", "PolicyUnavailable": "controller", "StepInput": "controller",
    "trajectory_cost": "cost", "velocity_spread": "cost",
    "closed_form_step": "dynamics", "saturate": "dynamics",
    "CentralizedController": "expert", "centralized_action": "expert",
    "delivered": "graph", "reachable": "graph", "shift_operator": "graph",
    "InitialState": "init", "sample_initial_state": "init",
    "SwarmPhysics": "physics",
    "Episode": "episode", "ImageSource": "episode", "Observation": "episode",
    "LinkStatus": "radio", "Radio": "radio",
    "Trajectory": "rollout",
}
__all__ = sorted(_EXPORTS)
__getattr__, __dir__ = lazy_exports(__name__, _EXPORTS)
