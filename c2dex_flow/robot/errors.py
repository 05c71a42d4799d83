"""Errors raised while loading robot hand descriptions and keypoint maps."""

from __future__ import annotations


class RobotDescriptionError(ValueError):
    """A URDF/MJCF file cannot be turned into a kinematic description."""


class RobotMapError(ValueError):
    """A YAML hand map is invalid; the message names the file, the key and the problem."""

    def __init__(self, path: object, key: str, problem: str) -> None:
        self.path = str(path)
        self.key = key
        self.problem = problem
        super().__init__(f"{self.path}: {key}: {problem}")
