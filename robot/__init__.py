"""What is true of a robot whatever runs it, computed from its ``RobotSpec`` alone.

The straight-line geometric model (``robot.geometry``), the rest posture and the one posture
sampler (``robot.postures``), rupture-state transitions (``robot.rupture``) and the one conversion
of a measurement into a ``SensorFrame`` (``robot.frames``). Plain numpy and schemas: a hardware
deployment imports this package, never the simulator.
"""
