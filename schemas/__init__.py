"""The bus language: the robot description, bus messages, key expressions and the codec."""

from schemas.robot import RobotSpec
from schemas.robots import available_robots, load_robot

__all__ = ["RobotSpec", "available_robots", "load_robot"]
