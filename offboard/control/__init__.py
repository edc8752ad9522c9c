"""The law, pure: trajectories, the two networks, the backstepping loops, and the controller class.

``NeuroAdaptiveBackstepping`` (``offboard.control.controller``) is the entry point for users; the compiled
kernels it calls live in ``networks``, ``law`` and ``trajectory``.
"""
