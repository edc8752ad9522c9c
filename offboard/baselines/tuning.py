"""One tuning procedure for every controller: the same search, budget, mission, vehicles and constraints.

Each controller's position-loop gains are searched (log scale, within the bounds of ``SPACES``) to minimize the
mean RMS position error of an offline flight (``offboard.evaluation.flight``, attitude output at 100 Hz) of
``TUNING_MISSION`` over ``SCENARIOS`` — the non-ideal default vehicle (``configs/vehicles/default.yaml``: 10 % heavier
than told, wind with gusts, sensor noise, a 10 ms late estimator) and the same vehicle 20 % lighter and 20 %
heavier than told, each with its state 60 ms late (the same mismatch on either side for every controller). A
candidate is infeasible (score ``inf``) when any flight fails
or when its setpoint is saturated (tilt beyond the service's ``max_tilt_deg`` or thrust beyond its limits) for
more than ``MAX_SATURATED_FRACTION`` of a flight: a controller is not allowed to buy accuracy by living on its
limits.

Every candidate must also respect one bandwidth limit, the same for all: each axis of its position loop,
linearized about hover with the mass it is told, has all poles in the left half plane and none faster than
``MAX_POLE_RAD_S`` (PX4's default attitude gain MC_ROLL_P = MC_PITCH_P = 6.5 /s: a position loop faster than the
attitude loop it commands is not a design, only a high gain). Candidates outside it are not flown.

The search (``search``): the starting gains (the controller's defaults) first; then half the budget of seeded
log-uniform random samples over the box (within the bandwidth limit); then a coordinate search from the best
point, each gain multiplied and divided by a step factor in turn (clipped to the box), the step halved after a
sweep without improvement. The same budget (flown evaluations), seed and scenarios for every controller.

Only the position loop is tuned: with attitude output the vehicle's own attitude loop (PX4's) flies the
attitude, so SE(3)'s ``k_R``, ``k_Ω`` and the law's attitude-loop gains do not act.

``px4-position`` (the vehicle's own position controller, sent the reference with velocity and acceleration
feed-forward) is tuned by the same search over its MPC_* gains (``Px4PositionGains``), each within the range
PX4 allows for it (``offboard.px4.params``: a PX4 user cannot set more); a range starting at 0 is searched from
``PX4_GAIN_FLOOR`` (the search is on a log scale). Its bandwidth limit is that of PX4's cascade (P position →
PI velocity → acceleration) linearized per axis about hover. Its saturation is not seen: the vehicle's
position controller limits tilt (MPC_TILTMAX_AIR) and thrust on its side and does not report it, so its
flights count no saturated time (every flight must still be ok).

``python -m offboard.baselines.tuning --out configs/baselines/gains.yaml`` writes the gains and how they were
found (search, budget, seed, scenarios, constraints, score per controller); :func:`offboard.baselines.load_gains`
reads them back.
"""

from __future__ import annotations

import argparse
import math
import sys
import time
from collections.abc import Callable, Mapping, Sequence
from concurrent.futures import ProcessPoolExecutor
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import yaml

from offboard.baselines.factory import Gains, NabGains, default_gains, nab_gains_of
from offboard.baselines.px4_position import PARAM_NAMES as PX4_PARAM_NAMES
from offboard.baselines.px4_position import PX4_POSITION, Px4PositionGains, param_specs, px4_position_poles
from offboard.baselines.se3 import Se3Gains
from offboard.config import load_config
from offboard.configtools import REPO_ROOT, ConfigError, load_yaml
from offboard.control.names import CONTROLLERS
from offboard.evaluation.flight import DEFAULT_SIM_CONFIG, flight_controller, fly
from offboard.evaluation.scenario import vehicle_overrides
from offboard.references import waypoints

DEFAULT_CONTROLLER_CONFIG = REPO_ROOT / "configs" / "airframe.yaml"
DEFAULT_BUDGET = 40
DEFAULT_SEED = 1
MAX_SATURATED_FRACTION = 0.02
MAX_POLE_RAD_S = 6.5  # PX4's default MC_ROLL_P / MC_PITCH_P (1/s): no position-loop pole faster than the attitude loop
MAX_DRAWS = 1000  # random draws per accepted sample before the search gives up on a box with no admissible point
HOLD_S = 2.0
# A square with a climb and a descent, flown through its corners (no stops) in 12 s: 3 m legs, 1.8 m/s and
# 1.2 m/s² horizontally at the peaks, then 2 s of hold at the start point.
TUNING_POINTS_M = ((0.0, 0.0, 5.0), (3.0, 0.0, 5.0), (3.0, 3.0, 6.5), (0.0, 3.0, 6.5), (0.0, 0.0, 5.0))
TUNING_LEG_S = 3.0
PX4_GAIN_FLOOR = 0.05  # where the log-scale search of a PX4 gain whose allowed range starts at 0 starts


@dataclass(frozen=True)
class TuningScenario:
    """A vehicle the candidates are flown on: campaign factors over the default vehicle file (see
    ``offboard.evaluation.scenario.vehicle_overrides``)."""

    name: str
    factors: Mapping[str, float]
    seed: int = 0


SCENARIOS = (
    TuningScenario("default vehicle", {}, 0),
    # The state 60 ms late: an estimator 10 ms late plus a link 20-30 ms late each way (the delay margin the tuned
    # gains must have to fly ``offboard faults``' delay row), on a vehicle as much lighter as heavier than told:
    # every controller is tuned over the same symmetric mismatch.
    TuningScenario("-20 % mass, 60 ms state delay", {"mass_error": -0.2, "estimator_delay_s": 0.06}, 1),
    TuningScenario("+20 % mass, 60 ms state delay", {"mass_error": 0.2, "estimator_delay_s": 0.06}, 2),
)


@dataclass(frozen=True)
class Param:
    """One searched gain: searched on a log scale within ``[low, high]``."""

    name: str
    low: float
    high: float


_SE3 = (Param("k_x_horizontal_1_s2", 0.3, 30.0), Param("k_x_vertical_1_s2", 0.3, 30.0),
        Param("k_v_horizontal_1_s", 0.3, 15.0), Param("k_v_vertical_1_s", 0.3, 15.0))
_NAB = (Param("Lambda1", 0.1, 5.0), Param("K_r1_minus_m_Lambda1", 0.2, 20.0), Param("K_i1", 0.02, 10.0))


def px4_space() -> tuple[Param, ...]:
    """``px4-position``'s search space: each MPC_* gain (``Px4PositionGains`` order) over PX4's allowed range, a
    range starting at 0 from ``PX4_GAIN_FLOOR``."""
    specs = param_specs()
    return tuple(Param(name, max(specs[name].min_value, PX4_GAIN_FLOOR), specs[name].max_value)
                 for name in PX4_PARAM_NAMES.values())


SPACES: dict[str, tuple[Param, ...]] = {
    "se3": _SE3,
    "se3-integral": (*_SE3, Param("k_i_horizontal_1_s3", 0.02, 10.0), Param("k_i_vertical_1_s3", 0.02, 10.0)),
    "nab": _NAB,
    "nab-frozen": _NAB,
    PX4_POSITION: px4_space(),
}


def tuning_mission() -> Any:
    """The mission every candidate flies (paper frame; see ``TUNING_POINTS_M``)."""
    return waypoints(np.array(TUNING_POINTS_M), durations_s=np.full(len(TUNING_POINTS_M) - 1, TUNING_LEG_S))


def gains_from_values(name: str, values: Sequence[float], mass_kg: float) -> Gains:
    """The gains of controller ``name`` for a point of its search space (``SPACES[name]`` order)."""
    v = [float(x) for x in values]
    if name == PX4_POSITION:
        return Px4PositionGains(*v)
    if name in ("nab", "nab-frozen"):
        lambda1, margin, k_i1 = v
        return NabGains(lambda1, margin + mass_kg * lambda1, k_i1)
    base = Se3Gains()
    k_i = np.array([v[4], v[4], v[5]]) if name == "se3-integral" else np.zeros(3)
    return Se3Gains(np.array([v[0], v[0], v[1]]), np.array([v[2], v[2], v[3]]), base.k_r_1_s2, base.k_omega_1_s,
                    k_i, base.integral_limit_m_s2)


def values_from_gains(name: str, gains: Gains, mass_kg: float) -> list[float]:
    """Inverse of :func:`gains_from_values` (horizontal gains: the north axis')."""
    if isinstance(gains, Px4PositionGains):
        return list(gains.as_dict().values())
    if isinstance(gains, NabGains):
        return [gains.lambda1, gains.k_r1 - mass_kg * gains.lambda1, gains.k_i1]
    v = [gains.k_x_1_s2[0], gains.k_x_1_s2[2], gains.k_v_1_s[0], gains.k_v_1_s[2]]
    if name == "se3-integral":
        v += [gains.k_i_1_s3[0], gains.k_i_1_s3[2]]
    return [float(x) for x in v]


def search(evaluate: Callable[[np.ndarray], float], space: Sequence[Param], start: Sequence[float], budget: int,
           seed: int, step_factor: float = 2.0, admissible: Callable[[np.ndarray], bool] | None = None,
           ) -> tuple[np.ndarray, float, list[tuple[list[float], float]]]:
    """Minimize ``evaluate`` over the box of ``space`` with exactly ``budget`` evaluations (see the module
    docstring); points that are not ``admissible`` are never evaluated (the start is evaluated regardless).
    Returns the best point, its score and every evaluation in order. The coordinate search ends early when
    its step has shrunk below 1 % without finding anything better."""
    if budget < 1:
        raise ValueError(f"the budget must be at least one evaluation, got {budget}")
    box_low = np.array([p.low for p in space], dtype=float)
    box_high = np.array([p.high for p in space], dtype=float)
    low, high = np.log(box_low), np.log(box_high)
    history: list[tuple[list[float], float]] = []

    def run(log_point: np.ndarray) -> float:
        point = np.clip(np.exp(log_point), box_low, box_high)  # exp(log(x)) may round past a bound
        score = float(evaluate(point))
        history.append(([float(x) for x in point], score))
        return score

    def allowed(log_point: np.ndarray) -> bool:
        return admissible is None or bool(admissible(np.clip(np.exp(log_point), box_low, box_high)))

    rng = np.random.default_rng(seed)
    best = np.clip(np.log(np.asarray(start, dtype=float)), low, high)
    best_score = run(best)
    for _ in range(max(0, budget // 2 - 1)):
        for _draw in range(MAX_DRAWS):
            candidate = rng.uniform(low, high)
            if allowed(candidate):
                break
        else:
            raise ValueError(f"no admissible point found in {MAX_DRAWS} draws: the box and the limit do not meet")
        score = run(candidate)
        if score < best_score:
            best, best_score = candidate, score
    step = math.log(step_factor)
    improved_in_sweep = False
    dim = 0
    direction = 1.0
    while len(history) < budget and step > math.log(1.01):
        candidate = best.copy()
        candidate[dim] = min(high[dim], max(low[dim], candidate[dim] + direction * step))
        if candidate[dim] != best[dim] and allowed(candidate):
            score = run(candidate)
            if score < best_score:
                best, best_score, improved_in_sweep = candidate, score, True
                continue  # keep going the same way along this gain
        if direction > 0.0:
            direction = -1.0
            continue
        direction = 1.0
        dim += 1
        if dim == len(space):
            dim = 0
            if not improved_in_sweep:
                step *= 0.5
            improved_in_sweep = False
    return np.clip(np.exp(best), box_low, box_high), best_score, history


def position_loop_poles(gains: Gains, mass_kg: float) -> np.ndarray:
    """Poles (rad/s) of each axis' position loop linearized about hover with the told mass, all axes together.

    SE(3): ``s² + k_v s + k_x`` (with the integral ``s³ + k_v s² + k_x s + k_i``). The law: ``−Λ1`` and the roots of
    ``m s² + (K_r1 − m Λ1) s + K_i1`` (its position loop is ``m ṙ1 = −(K_r1 − m Λ1) r1 − K_i1 ∫r1``,
    ``r1 = ė1 + Λ1 e1``; configs/airframe.yaml). PX4's cascade (``px4-position``): per axis
    ``s³ + K_v s² + (K_v K_p + K_i) s + K_i K_p`` (``offboard.baselines.px4_position``; the mass does not enter,
    the vehicle scales acceleration to thrust by its hover thrust).
    """
    if isinstance(gains, Px4PositionGains):
        return px4_position_poles(gains)
    if isinstance(gains, NabGains):
        rest = np.roots([mass_kg, gains.k_r1 - mass_kg * gains.lambda1, gains.k_i1])
        return np.concatenate([[-gains.lambda1], rest])
    poles = []
    for i in range(3):
        kx, kv, ki = gains.k_x_1_s2[i], gains.k_v_1_s[i], gains.k_i_1_s3[i]
        poles.append(np.roots([1.0, kv, kx, ki] if ki > 0.0 else [1.0, kv, kx]))
    return np.concatenate(poles)


def within_bandwidth(gains: Gains, mass_kg: float, max_pole_rad_s: float = MAX_POLE_RAD_S) -> bool:
    """Every position-loop pole stable and no faster than ``max_pole_rad_s`` (see :func:`position_loop_poles`)."""
    poles = position_loop_poles(gains, mass_kg)
    return bool(np.all(poles.real < 0.0) and np.all(np.abs(poles) <= max_pole_rad_s))


@dataclass(frozen=True)
class TuningResult:
    """How one controller was tuned."""

    name: str
    gains: Gains
    score_m: float
    start_gains: Gains
    start_score_m: float
    evaluations: int
    feasible: int
    per_scenario_rms_m: dict[str, float]
    wall_s: float
    mass_kg: float = 1.0

    @property
    def moved(self) -> bool:
        """The search left its start: the tuned gains differ from the start gains."""
        return self.gains.as_dict() != self.start_gains.as_dict()


def evaluate_gains(name: str, gains: Gains, controller_config: str | Path = DEFAULT_CONTROLLER_CONFIG,
                   sim_config: str | Path = DEFAULT_SIM_CONFIG) -> tuple[float, dict[str, float]]:
    """Score of ``gains`` for controller ``name``: the mean RMS error (m) over ``SCENARIOS`` of the tuning mission,
    ``inf`` when a flight fails or saturates more than ``MAX_SATURATED_FRACTION`` of its time; and the RMS of
    each scenario (``inf`` for an infeasible one)."""
    cfg = load_config(controller_config)
    vehicle = load_yaml(sim_config)
    mission = tuning_mission()
    flight_s = mission.tf_s - mission.t0_s + HOLD_S
    per: dict[str, float] = {}
    for sc in SCENARIOS:
        try:
            ctrl = flight_controller(name, cfg, mission, gains)
        except ValueError:
            return math.inf, {s.name: math.inf for s in SCENARIOS}
        r = fly(ctrl, mission, sim_config=sim_config, sim_overrides=vehicle_overrides(vehicle, sc.factors, sc.seed),
                hold_s=HOLD_S)
        feasible = r.ok and r.saturated_s <= MAX_SATURATED_FRACTION * flight_s
        per[sc.name] = r.rms_norm_m if feasible else math.inf
    scores = list(per.values())
    return (float(np.mean(scores)) if all(math.isfinite(s) for s in scores) else math.inf), per


def tune(name: str, budget: int = DEFAULT_BUDGET, seed: int = DEFAULT_SEED,
         controller_config: str | Path = DEFAULT_CONTROLLER_CONFIG,
         sim_config: str | Path = DEFAULT_SIM_CONFIG) -> TuningResult:
    """Tune controller ``name`` by the one procedure (module docstring), starting from its default gains
    (``px4-position``: PX4's default MPC_* values)."""
    if name not in SPACES:
        raise ValueError(f"unknown controller {name!r}: choose one of {', '.join(CONTROLLERS)}")
    t0 = time.perf_counter()
    law = load_config(controller_config).law
    if name == PX4_POSITION:
        start_gains: Gains = Px4PositionGains.defaults()
    else:
        start_gains = default_gains(name, law) if name != "nab-frozen" else nab_gains_of(law)

    def evaluate(point: np.ndarray) -> float:
        return evaluate_gains(name, gains_from_values(name, point, law.mass_kg), controller_config, sim_config)[0]

    def admissible(point: np.ndarray) -> bool:
        return within_bandwidth(gains_from_values(name, point, law.mass_kg), law.mass_kg)

    best, score, history = search(evaluate, SPACES[name], values_from_gains(name, start_gains, law.mass_kg), budget,
                                  seed, admissible=admissible)
    gains = gains_from_values(name, best, law.mass_kg)
    _, per = evaluate_gains(name, gains, controller_config, sim_config)
    return TuningResult(name, gains, score, start_gains, history[0][1], len(history),
                        sum(1 for _, s in history if math.isfinite(s)), per, time.perf_counter() - t0, law.mass_kg)


def _finite_or_none(x: float) -> float | None:
    return float(x) if math.isfinite(x) else None


def results_document(results: Sequence[TuningResult], budget: int, seed: int, command: str) -> dict[str, Any]:
    """The gains file's content: how the gains were found, then each controller's gains and scores."""
    return {
        "tuning": {
            "procedure": "offboard.baselines.tuning: the same search, budget, mission, vehicles and constraints for "
                         "every controller",
            "search": "start at the controller's default gains; seeded log-uniform random samples for half the "
                      "budget; then coordinate search from the best (x/÷ 2, halved after a sweep without gain)",
            "budget_evaluations": budget,
            "seed": seed,
            "objective": "mean RMS position error (m) over the scenarios, true position vs reference, offline "
                         "flights at 100 Hz with attitude output",
            "mission": f"waypoints {[list(p) for p in TUNING_POINTS_M]} m (north, east, up), {TUNING_LEG_S:g} s per "
                       f"leg through the corners, then {HOLD_S:g} s hold",
            "scenarios": [{"name": s.name, "factors": dict(s.factors), "seed": s.seed} for s in SCENARIOS],
            "constraints": f"every flight ok (no crash, divergence, error over 5 m); setpoint saturated (tilt over "
                           f"the service's max_tilt_deg or thrust limits) at most {MAX_SATURATED_FRACTION:.0%} of "
                           f"each flight; every linearized position-loop pole stable and at most {MAX_POLE_RAD_S:g} "
                           "rad/s (PX4's default attitude gain)",
            "tuned": "position loop only (attitude output: the vehicle's attitude loop flies the attitude)",
            "px4-position": f"PX4's MPC_* position-loop gains within PX4's allowed ranges (a range from 0 searched "
                            f"from {PX4_GAIN_FLOOR:g}); bandwidth of PX4's cascade linearized about hover "
                            "(s^3 + K_v s^2 + (K_v K_p + K_i) s + K_i K_p per axis); its saturation is the "
                            "vehicle's, not reported, so not counted",
            "command": command,
        },
        "controllers": {
            r.name: {
                "gains": r.gains.as_dict(),
                "score": _finite_or_none(r.score_m),
                "fastest_pole_rad_s": round(float(np.max(np.abs(position_loop_poles(r.gains, r.mass_kg)))), 3),
                "per_scenario_rms_m": {k: _finite_or_none(v) for k, v in r.per_scenario_rms_m.items()},
                "start_gains": r.start_gains.as_dict(),
                "start_score": _finite_or_none(r.start_score_m),
                "moved_from_start": r.moved,
                "evaluations": r.evaluations,
                "feasible_evaluations": r.feasible,
                "wall_s": round(r.wall_s, 1),
            } for r in results
        },
    }


def _tune_args(args: tuple[str, int, int, str, str]) -> TuningResult:
    return tune(*args)


def main(argv: Sequence[str] | None = None) -> int:
    """``python -m offboard.baselines.tuning``: tune the controllers and write the gains file."""
    parser = argparse.ArgumentParser(prog="python -m offboard.baselines.tuning", description=__doc__.splitlines()[0])
    parser.add_argument("--controllers", nargs="+", default=list(CONTROLLERS), choices=CONTROLLERS,
                        help="controllers to tune (default: all)")
    parser.add_argument("--budget", type=int, default=DEFAULT_BUDGET,
                        help=f"flight evaluations per controller (default {DEFAULT_BUDGET})")
    parser.add_argument("--seed", type=int, default=DEFAULT_SEED, help=f"search seed (default {DEFAULT_SEED})")
    parser.add_argument("--workers", type=int, default=1, help="processes, one controller each (default 1)")
    parser.add_argument("--config", default=str(DEFAULT_CONTROLLER_CONFIG),
                        help="the law's configuration (mass, gravity, law parameters)")
    parser.add_argument("--sim", default=str(DEFAULT_SIM_CONFIG), help="the emulator's vehicle file")
    parser.add_argument("--out", required=True, help="gains file to write (YAML)")
    args = parser.parse_args(argv)
    if args.budget < 1:
        parser.error(f"--budget must be >= 1, got {args.budget}")
    if args.workers < 1:
        parser.error(f"--workers must be >= 1, got {args.workers}")
    try:
        load_config(args.config)
        load_yaml(args.sim)
    except ConfigError as exc:
        parser.error(str(exc))
    jobs = [(name, args.budget, args.seed, args.config, args.sim) for name in args.controllers]
    if args.workers > 1:
        with ProcessPoolExecutor(max_workers=args.workers) as pool:
            results = list(pool.map(_tune_args, jobs))
    else:
        results = [_tune_args(j) for j in jobs]
    for r in results:
        print(f"{r.name:13s} RMS {r.score_m:.4f} m (start {r.start_score_m:.4f} m) after {r.evaluations} evaluations "
              f"({r.feasible} feasible), {r.wall_s:.0f} s: {r.gains.as_dict()}")
        if not r.moved:
            print(f"{r.name:13s} note: the gains did not move from their start (no candidate beat it): they are "
                  "the start gains, not tuned ones")
    argv_text = " ".join(sys.argv[1:] if argv is None else argv)
    doc = results_document(results, args.budget, args.seed, f"python -m offboard.baselines.tuning {argv_text}")
    out = Path(args.out)
    out.parent.mkdir(parents=True, exist_ok=True)
    out.write_text("# Written by offboard.baselines.tuning; read by offboard.baselines.load_gains.\n"
                   + yaml.safe_dump(doc, sort_keys=False, width=110, allow_unicode=True))
    print(f"wrote {out}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
