"""Learned models the agents run: CNN front-ends (eq. 5; the frozen drone detector of Section
VI-F among them) and graph networks (DAGNN eqs. 7-9, GRNN eqs. 10-12), each with a batched
training form and a per-agent message form."""

from vgai_agent.models.cnn import CNN_REGISTRY, make_cnn
from vgai_agent.models.detector import BoxDetector, DetectorFrontEnd, box_features
from vgai_agent.models.gnn import DAGNN, GRNN, GraphPolicy, delayed_aggregation
from vgai_agent.models.policy import FlockPolicy, StateFrontEnd

__all__ = [
    "CNN_REGISTRY", "DAGNN", "GRNN", "BoxDetector", "DetectorFrontEnd", "FlockPolicy",
    "GraphPolicy", "StateFrontEnd", "box_features", "delayed_aggregation", "make_cnn",
]
