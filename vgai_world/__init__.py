"""vgai_world: the flocking problem's physics (MuJoCo), expert, link models, cost and rendering."""

# first: picks MUJOCO_GL before physics imports mujoco (see vgai_world/glenv.py)
import vgai_world.glenv  # noqa: F401
from vgai_world.config import ConfigError, FlockConfig
from vgai_world.controller import AgentObs, AgentPolicy, Controller, Message, StepInput
from vgai_world.cost import trajectory_cost, velocity_spread
from vgai_world.expert import CentralizedController, centralized_action
from vgai_world.graph import delivered, reachable, shift_operator
from vgai_world.init import InitialState, sample_initial_state
from vgai_world.physics import SwarmPhysics, saturate
from vgai_world.rollout import Trajectory, rollout

__all__ = [
    "AgentObs", "AgentPolicy", "CentralizedController", "ConfigError", "Controller",
    "FlockConfig", "InitialState", "Message", "StepInput", "SwarmPhysics", "Trajectory",
    "centralized_action", "delivered", "reachable", "rollout", "sample_initial_state",
    "saturate", "shift_operator", "trajectory_cost", "velocity_spread",
]
