"""MuJoCo twins built from a RobotSpec, named physical effects, rupture injection, the geometric model."""
