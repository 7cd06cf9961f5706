"""The controller's model of the robot per tick: the input checks and RobotState (one Pinocchio
pass, one Coal query).
"""
