"""The simulated operator: traits, latent affect, physiological and facial drive, hands on the master arms.

Annotation of the operator's states lives in sim/annotation.py; the world-free calibration against the paper's
Table II in sim/operator/calibrate.py.
"""

from sim.operator.affect import AffectContext, AffectProcess, StateTimeline
from sim.operator.config import OperatorConfig, load_operator_config
from sim.operator.errors import ERROR_KINDS, draw_error, error_probability
from sim.operator.face import FaceDriver, expression
from sim.operator.fatigue import Fatigue
from sim.operator.hands import HandsCommand, HandsPlanner, Reach, ReachPlan, fitts_time
from sim.operator.minjerk import MinJerkSegment, Track
from sim.operator.physiology import PhysioDrive, PhysioDriver, target_drive
from sim.operator.traits import OperatorTraits, sample_traits

__all__ = [
    "ERROR_KINDS",
    "AffectContext",
    "AffectProcess",
    "FaceDriver",
    "Fatigue",
    "HandsCommand",
    "HandsPlanner",
    "MinJerkSegment",
    "OperatorConfig",
    "OperatorTraits",
    "PhysioDrive",
    "PhysioDriver",
    "Reach",
    "ReachPlan",
    "StateTimeline",
    "Track",
    "draw_error",
    "error_probability",
    "expression",
    "fitts_time",
    "load_operator_config",
    "sample_traits",
    "target_drive",
]
