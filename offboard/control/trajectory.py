"""The minimum-jerk segment and hover, under their former name: they live in ``offboard.references``."""

from offboard.references.segment import REFERENCE_SIZE, MinimumJerk, hover, min_jerk_sample

__all__ = ["REFERENCE_SIZE", "MinimumJerk", "hover", "min_jerk_sample"]
