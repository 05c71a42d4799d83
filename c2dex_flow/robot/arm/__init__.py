"""Robot arms carrying the project's hands: descriptions, kinematics, placement, whole-arm IK.

`load_g1_arm(side, waist=...)` → `ArmModel` (the Unitree G1 with the Inspire; docs/arm.md).
"""

from .errors import ArmInputError
from .g1 import G1Config, load_g1_arm
from .model import ArmModel, Table

__all__ = ["ArmInputError", "ArmModel", "G1Config", "Table", "load_g1_arm"]
