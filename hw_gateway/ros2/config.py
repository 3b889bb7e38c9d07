"""Configuration of the ``ros2`` backend: where the robot is on the ROS graph, how long to wait."""

from __future__ import annotations

import os
from typing import TYPE_CHECKING, Literal

from pydantic import BaseModel, ConfigDict, Field

from hw_gateway.ros2.cdr import FLOAT64_MULTI_ARRAY
from schemas.robot import RobotSpec

if TYPE_CHECKING:
    from hw_gateway.ros2.backend import Ros2Plant

CommandType = Literal["std_msgs/msg/Float64MultiArray", "sensor_msgs/msg/JointState"]
LOCAL_ROUTER = "tcp/127.0.0.1:7447"


def default_connect() -> list[str]:
    """``RMAE_ROS2_ZENOH_CONNECT``, else the bus router (``RMAE_ZENOH_CONNECT``), comma separated.

    With no variable set it is rmw_zenoh's own default, a router on this host.
    """
    text = os.environ.get("RMAE_ROS2_ZENOH_CONNECT") or os.environ.get("RMAE_ZENOH_CONNECT")
    if not text:
        return [LOCAL_ROUTER]
    return [e.strip() for e in text.split(",") if e.strip()]


class Ros2Config(BaseModel):
    """Where the robot is on the ROS graph and how long the gateway waits for it."""

    model_config = ConfigDict(extra="forbid")
    kind: Literal["ros2"] = "ros2"
    domain_id: int = Field(0, ge=0, le=232, description="ROS_DOMAIN_ID of the robot")
    namespace: str | None = Field(None, description="robot namespace; None means /<robot name>")
    node_name: str = "rmae_gateway"
    muscle_state_topic: str = "muscle_states"
    joint_state_topic: str | None = Field("joint_states", description="None: angles not measured")
    command_topic: str = "muscle_length_targets"
    command_type: CommandType = FLOAT64_MULTI_ARRAY
    zenoh_mode: Literal["client", "peer"] = "client"
    zenoh_connect: list[str] = Field(
        default_factory=lambda: default_connect(),
        description="the router the robot uses; default RMAE_ROS2_ZENOH_CONNECT, else the bus's",
    )
    activate_timeout_s: float = Field(3.0, gt=0.0, description="wait for the robot at activate")
    stale_after_s: float = Field(0.25, gt=0.0, description="a reading older than this is refused")
    advance_timeout_s: float = Field(0.5, gt=0.0, description="longest wait for the next frame")
    time_origin: Literal["first_frame", "robot"] = Field(
        "first_frame", description="plant time 0: the first frame seen, or the robot's own epoch"
    )

    def build(self, spec: RobotSpec) -> Ros2Plant:
        from hw_gateway.ros2.backend import Ros2Plant

        return Ros2Plant(spec, self)

    def ns(self, spec: RobotSpec) -> str:
        return self.namespace if self.namespace is not None else f"/{spec.name}"
