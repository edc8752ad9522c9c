"""Evaluation: offline flights of any controller on the emulator's vehicle, and campaigns of them.

``campaign`` reads a campaign file and expands it into runs, ``execute`` flies them (local processes or Ray) into one
resumable table, ``summary`` turns the table into statistics and figures.
"""
