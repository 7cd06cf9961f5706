"""The two solvers of the hierarchy and their parts: the projector, the cascade with its level
builder, joint-limit rows, the QP engines and the polish; the registry of solvers.
"""
