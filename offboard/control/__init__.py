"""The law, pure: the two networks, the backstepping loops, and the controller class.

``NeuroAdaptiveBackstepping`` (``offboard.control.controller``) is the entry point for users; the compiled
kernels it calls live in ``networks`` and ``law``. What it follows is any reference of ``offboard.references``
(``trajectory`` keeps the former import path of the minimum-jerk segment and hover).
"""
