"""MuJoCo twins built from a RobotSpec: physical effects, rupture injection, the geometric model."""
