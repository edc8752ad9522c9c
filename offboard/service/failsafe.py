"""The service's failsafe rules, all in one place, as plain state over explicit times (no clocks, no I/O).

================================  ==========================================================================
condition                         reaction
================================  ==========================================================================
state older than                  learning frozen, level hover setpoints (repeated by the watchdog); after
``safety.max_state_age_s``        ``failsafe_after_s`` more (wall clock) while engaged: ``failsafe_action``
(or a NaN/degenerate sample)
no usable command from the law    learning frozen, level hover setpoint; after ``failsafe_after_s`` (vehicle
(degenerate demand, non-finite)   time) while engaged: ``failsafe_action``
‖Ŵ‖ above                         learning frozen for the rest of the flight
``safety.weight_norm_max``
the vehicle left OFFBOARD         law paused, hover setpoints. When an outage explains it (state stale or a
after an outage                   time gap on our side, a failing law, or the vehicle announcing its failsafe
                                  in a STATUSTEXT, within ``OUTAGE_WINDOW_S``): re-engaged when the state is
                                  fresh and the vehicle slower than ``RESUME_MAX_SPEED_M_S``, at most
                                  ``max_resumes`` times
the vehicle left OFFBOARD         a pilot (RC mode switch) or a ground station took it: never re-engaged, no
while all was well                mode commanded, the flight ends there
================================  ==========================================================================

The failsafe action is commanded once per engagement (:meth:`FailsafeRules.engaged_again` re-arms it).
"""

from __future__ import annotations

import math

from offboard.service.config import ServiceConfig

RESUME_FRESH_S = 0.5
# An outage (ours, or announced by the vehicle) this recent explains a loss of OFFBOARD: PX4's COM_OF_LOSS_T
# (1 s by default) plus its failsafe reaction and the link's latency.
OUTAGE_WINDOW_S = 3.0
# A jump of the vehicle's clock between two state samples this long is an outage (PX4's offboard loss needs
# COM_OF_LOSS_T = 1 s without setpoints; in lockstep an outage costs vehicle time, not wall time).
OUTAGE_GAP_S = 0.5
_FAILSAFE_WORDS = ("offboard", "failsafe")
RESUME_MAX_SPEED_M_S = 0.3  # the new move starts at rest: wait for the vehicle's Hold to brake


class FailsafeRules:
    """Tracks the failsafe conditions; the service asks it what to do.

    Times: ``wall_s`` arguments are a monotonic wall clock (s), ``t_s`` the vehicle's time (s).
    """

    def __init__(self, cfg: ServiceConfig) -> None:
        self.cfg = cfg
        self.stale = False
        self.stale_since_wall_s = 0.0
        self.fresh_since_wall_s = 0.0
        self.law_failing_since_s = math.nan
        self.weights_frozen = False
        self.action_commanded = False
        self.last_trouble_wall_s = -math.inf  # the newest sign of an outage on our side
        self.last_vehicle_failsafe_wall_s = -math.inf  # the newest failsafe the vehicle announced

    # outages
    def note_trouble(self, wall_s: float) -> None:
        """Something on our side could have stopped the setpoints at ``wall_s`` (stale state, a time gap,
        a failing law)."""
        self.last_trouble_wall_s = wall_s

    def note_vehicle_text(self, text: str, wall_s: float) -> None:
        """A STATUSTEXT of the vehicle; one that speaks of offboard or a failsafe is a failsafe announcement."""
        low = text.lower()
        if any(w in low for w in _FAILSAFE_WORDS):
            self.last_vehicle_failsafe_wall_s = wall_s

    def sample_gap(self, gap_s: float, wall_s: float) -> None:
        """Two state samples ``gap_s`` of vehicle time apart, the second received at ``wall_s``."""
        if gap_s > OUTAGE_GAP_S:
            self.last_trouble_wall_s = wall_s

    def outage_explains_loss(self, left_wall_s: float) -> bool:
        """Whether the vehicle leaving OFFBOARD at ``left_wall_s`` is explained by an outage (then the flight may
        resume); otherwise a pilot or a ground station switched the mode and the vehicle is theirs.

        The evidence may come just after the mode change (the first sample after an outage shows the jump of
        the vehicle's clock): ask once a state sample newer than the mode change has arrived."""
        return (self.stale or abs(left_wall_s - self.last_trouble_wall_s) <= OUTAGE_WINDOW_S
                or abs(left_wall_s - self.last_vehicle_failsafe_wall_s) <= OUTAGE_WINDOW_S)

    # state freshness
    def state_lost(self, wall_s: float) -> bool:
        """The state went stale at ``wall_s``; True when it was fresh until now."""
        if self.stale:
            return False
        self.stale = True
        self.last_trouble_wall_s = wall_s
        self.stale_since_wall_s = wall_s
        return True

    def state_back(self, wall_s: float) -> float:
        """Fresh state again; returns how long it was lost (s)."""
        self.stale = False
        self.fresh_since_wall_s = wall_s
        self.last_trouble_wall_s = wall_s
        return wall_s - self.stale_since_wall_s

    def stale_action_due(self, wall_s: float, engaged: bool) -> bool:
        """Whether the failsafe action must be commanded now for stale state (once)."""
        return (self.stale and engaged and not self.action_commanded
                and wall_s - self.stale_since_wall_s >= self.cfg.failsafe_after_s)

    # the law's output
    def law_failed(self, t_s: float) -> bool:
        """The law gave no usable command at ``t_s``; True on the first failure of a run."""
        if math.isnan(self.law_failing_since_s):
            self.law_failing_since_s = t_s
            return True
        return False

    def law_recovered(self, t_s: float) -> float | None:
        """A usable command at ``t_s``: how long the law had been failing (s), or None when it was not."""
        if math.isnan(self.law_failing_since_s):
            return None
        lasted = t_s - self.law_failing_since_s
        self.law_failing_since_s = math.nan
        return lasted

    @property
    def law_failing(self) -> bool:
        return not math.isnan(self.law_failing_since_s)

    def law_action_due(self, t_s: float, engaged: bool) -> bool:
        """Whether the failsafe action must be commanded now for a failing law (once)."""
        return (engaged and not self.action_commanded and self.law_failing
                and t_s - self.law_failing_since_s >= self.cfg.failsafe_after_s)

    def weights_exceeded(self, w1_norm: float, w2_norm: float) -> bool:
        """True once, when a weight norm first exceeds ``weight_norm_max`` (learning frozen from then on)."""
        if self.weights_frozen or max(w1_norm, w2_norm) <= self.cfg.weight_norm_max:
            return False
        self.weights_frozen = True
        return True

    # engagement
    def command_action(self) -> None:
        """The failsafe action is being commanded (not again in this engagement)."""
        self.action_commanded = True

    def engaged_again(self) -> None:
        """OFFBOARD re-engaged: the law's failure run and the one-shot action start afresh."""
        self.action_commanded = False
        self.law_failing_since_s = math.nan

    def resume_refused(self, resumes: int) -> str | None:
        """Why the flight must not be resumed after an offboard loss (None: it may)."""
        if not self.cfg.resume_after_loss:
            return "vehicle left offboard; not resuming (mission.resume_after_loss: false)"
        if resumes >= self.cfg.max_resumes:
            return (f"vehicle left offboard again after {resumes} resumptions (mission.max_resumes = "
                    f"{self.cfg.max_resumes}); leaving it in its mode")
        return None

    def fresh_for_resume(self, wall_s: float, speed_m_s: float) -> bool:
        """State fresh for ``RESUME_FRESH_S`` and the vehicle below ``RESUME_MAX_SPEED_M_S``."""
        return (not self.stale and wall_s - self.fresh_since_wall_s > RESUME_FRESH_S
                and speed_m_s < RESUME_MAX_SPEED_M_S)

    def learning_allowed(self, law_phase: bool) -> bool:
        """The networks may learn: in a law phase, with fresh state, a working law and weights in bounds."""
        return law_phase and not (self.stale or self.law_failing or self.weights_frozen)
