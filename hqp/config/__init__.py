"""Configuration: the scenario schema, its checks against the robot, IK for the start posture, and
building a controller from a scenario.
"""
