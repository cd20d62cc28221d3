"""Learned models the agents run: CNN front-ends (eq. 5) and graph networks (DAGNN eqs. 7-9,
GRNN eqs. 10-12), each with a batched training form and a per-agent message form."""

from vgai_agent.models.cnn import CNN_REGISTRY, make_cnn
from vgai_agent.models.gnn import DAGNN, GRNN, GraphPolicy, delayed_aggregation
from vgai_agent.models.policy import FlockPolicy, StateFrontEnd

__all__ = [
    "CNN_REGISTRY", "DAGNN", "GRNN", "FlockPolicy", "GraphPolicy", "StateFrontEnd",
    "delayed_aggregation", "make_cnn",
]
