"""The control tick: the controller (owns the torque box and the row bases), the external-torque
compensation, the compiled seam.
"""
