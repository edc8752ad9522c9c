"""Robustness campaigns: a YAML grid (or random sample) of scenario factors → one deterministic flight per run →
one table, resumable, run on local processes or on Ray.

A campaign file::

    campaign:
      vehicle: ../vehicles/default.yaml          # the emulator's vehicle every run starts from (a vehicle file)
      controller_config: ../airframe.yaml   # the law's gains (and the baselines' vehicle description)
      controllers: [nab, nab-frozen, se3, se3-integral]
      missions: [../missions/figure8.yaml, ../missions/square.yaml]
      seeds: 20                             # flights per cell; seed k is the same in every cell (common numbers)
      sampling: grid                        # grid: every combination | random: `samples` draws
      factors:
        mass_error: [-0.3, 0.0, 0.3]        # vehicle mass and inertia vs what the controller is told (fraction)
        wind_m_s: [0.0, 2.5, 5.0]           # steady horizontal wind, direction drawn from the seed

A *scenario* is one combination of factor values; a *cell* is (mission, scenario, controller); a *run* is a cell and
a seed. Runs are identified by a hash of everything that determines them (the files' contents included), so a rerun
into the same directory skips what its table already holds, and an edited mission or vehicle is flown again.
"""

from __future__ import annotations

import dataclasses
import hashlib
import itertools
import json
import math
from collections.abc import Callable, Iterable, Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from offboard.configtools import Section, load_yaml
from offboard.missions import mission_files


@dataclass(frozen=True)
class Factor:
    """A scenario factor: its unit, its value when the campaign does not vary it, and what it means."""

    name: str
    unit: str
    neutral: float
    meaning: str
    link: bool = False  # needs the MAVLink path (the service against the emulator), not the offline flight


FACTORS: dict[str, Factor] = {f.name: f for f in (
    Factor("mass_error", "fraction", math.nan, "vehicle mass and inertia relative to what the controller is told "
                                                "(the vehicle file's when not varied)"),
    Factor("wind_m_s", "m/s", math.nan, "steady horizontal wind speed, its direction drawn from the run's seed "
                                         "(the vehicle file's wind when not varied)"),
    Factor("gust_std_m_s", "m/s", math.nan, "gust standard deviation (the vehicle file's when not varied)"),
    Factor("noise_scale", "x", 1.0, "scale on every sensor noise standard deviation of the vehicle file (0: none)"),
    Factor("estimator_delay_s", "s", math.nan, "estimator output delay (the vehicle file's when not varied)"),
    Factor("initial_error_m", "m", 0.0, "horizontal distance of the start from the reference's start, direction "
                                         "drawn from the seed"),
    Factor("link_delay_s", "s", 0.0, "one-way MAVLink delay, both directions", link=True),
    Factor("link_loss", "fraction", 0.0, "MAVLink packet loss, both directions", link=True),
)}

CONTROLLERS = ("nab", "nab-frozen", "se3", "se3-integral", "px4-position")


@dataclass(frozen=True)
class CampaignSpec:
    """A validated campaign file (paths resolved relative to it)."""

    source: str
    vehicle_config: Path
    controller_config: Path
    controllers: tuple[str, ...]
    missions: tuple[Path, ...]
    factors: dict[str, tuple[float, ...]]       # listed values (grid axes; random sampling picks among them)
    seeds: int
    sampling: str = "grid"
    samples: int = 0
    sampling_seed: int = 0
    rate_hz: float = 100.0
    ranges: dict[str, tuple[float, float]] = field(default_factory=dict)  # {min, max}: drawn uniformly (random)
    gains: Path | None = None   # a gains file (offboard.baselines.load_gains) for the controllers it lists
    hold_s: float = 3.0         # flown at the reference's end point after it ends, s
    max_error_m: float = 5.0    # a position error beyond this fails the run, m
    output: str = "attitude"    # the law's setpoints: attitude (SET_ATTITUDE_TARGET) or torque (actuator controls)
    fingerprint: str = field(default="", compare=False)


@dataclass(frozen=True)
class Run:
    """One flight of a campaign."""

    index: int
    controller: str
    mission: str                          # mission file, as the campaign names it (relative to the campaign file)
    scenario: tuple[tuple[str, float], ...]  # factor values, in FACTORS order
    seed: int
    run_id: str

    @property
    def factors(self) -> dict[str, float]:
        return dict(self.scenario)

    @property
    def scenario_label(self) -> str:
        """A short readable name of the scenario: the factors that differ from their neutral value."""
        parts = [f"{k}={v:g}" for k, v in self.scenario if not _same(v, FACTORS[k].neutral)]
        return " ".join(parts) or "nominal"

    @property
    def needs_link(self) -> bool:
        return any(FACTORS[k].link and not _same(v, FACTORS[k].neutral) for k, v in self.scenario)


def spread(runs: Sequence[Run], limit: int) -> list[Run]:
    """At most ``limit`` of ``runs`` spread over the campaign's cells (controller × mission × scenario): every
    cell's first seed before any cell's second, and so on; in the campaign's order within a round."""
    by_cell: dict[tuple[str, str, tuple[tuple[str, float], ...]], list[Run]] = {}
    for run in runs:
        by_cell.setdefault((run.controller, run.mission, run.scenario), []).append(run)
    chosen: list[Run] = []
    for depth in range(max((len(c) for c in by_cell.values()), default=0)):
        for cell in by_cell.values():
            if depth < len(cell) and len(chosen) < limit:
                chosen.append(cell[depth])
    return sorted(chosen, key=lambda r: r.index)


def _same(a: float, b: float) -> bool:
    return (math.isnan(a) and math.isnan(b)) or a == b


def load_campaign(path: str | Path) -> CampaignSpec:
    """Read and validate a campaign file; every problem is a ``ConfigError`` naming the file and key."""
    path = Path(path)
    data = load_yaml(path)
    source = str(path)
    root = Section(data, source)
    root.expect(("campaign",))
    c = root.section("campaign", required=True)
    c.expect(("vehicle", "controller_config", "gains", "controllers", "missions", "seeds", "sampling", "samples",
              "sampling_seed", "rate_hz", "hold_s", "max_error_m", "output", "factors"))
    base = path.parent
    vehicle = _existing_file(c, "vehicle", base)
    controller_config = _existing_file(c, "controller_config", base)
    controllers = tuple(_string_list(c, "controllers"))
    for name in controllers:
        if name not in CONTROLLERS:
            raise c.error("controllers", f"unknown controller {name!r} (known: {', '.join(CONTROLLERS)})")
    if len(set(controllers)) != len(controllers):
        raise c.error("controllers", "lists a controller twice")
    missions = []
    for m in _string_list(c, "missions"):
        p = base / m
        if not p.is_file():
            raise c.error("missions", f"mission file not found: {p}")
        missions.append(Path(m))
    seeds = c.integer("seeds", 1, min_value=1)
    sampling = c.string("sampling", "grid", choices=("grid", "random"))
    samples = c.integer("samples", 0, min_value=0)
    if sampling == "random" and samples == 0:
        raise c.error("samples", "random sampling needs samples >= 1 (the number of scenarios drawn)")
    if sampling == "grid" and c.has("samples"):
        raise c.error("samples", "only for sampling: random")
    sampling_seed = c.integer("sampling_seed", 0, min_value=0)
    gains = _existing_file(c, "gains", base) if c.has("gains") else None
    rate_hz = c.number("rate_hz", 100.0, positive=True)
    hold_s = c.number("hold_s", 3.0, min_value=0.0)
    max_error_m = c.number("max_error_m", 5.0, positive=True)
    output = c.string("output", "attitude", choices=("attitude", "torque"))
    factors, ranges = _factors(c.section("factors"), sampling)
    c.close()
    root.close()
    spec = CampaignSpec(source, vehicle, controller_config, controllers, tuple(missions), factors, seeds, sampling,
                        samples, sampling_seed, rate_hz, ranges, gains, hold_s, max_error_m, output)
    return dataclasses.replace(spec, fingerprint=_fingerprint(spec))


def _existing_file(s: Section, name: str, base: Path) -> Path:
    value = s.string(name)
    p = base / value
    if not p.is_file():
        raise s.error(name, f"file not found: {p}")
    return p


def _string_list(s: Section, name: str) -> list[str]:
    value = s.raw(name)
    if isinstance(value, str):
        value = [value]
    if not isinstance(value, list) or not value or not all(isinstance(v, str) for v in value):
        raise s.error(name, "must be a non-empty list of names")
    return value


def _factors(s: Section, sampling: str) -> tuple[dict[str, tuple[float, ...]], dict[str, tuple[float, float]]]:
    out: dict[str, tuple[float, ...]] = {}
    ranges: dict[str, tuple[float, float]] = {}
    for name, value in s.data.items():
        if name not in FACTORS:
            raise s.error(str(name), f"unknown factor (known: {', '.join(FACTORS)})")
        s.raw(name)
        if isinstance(value, Mapping):
            if sampling != "random":
                raise s.error(name, "a {min, max} range needs sampling: random (a grid takes a list of values)")
            r = Section(value, s.source, s.key(name))
            lo, hi = r.number("min"), r.number("max")
            r.close()
            if hi < lo:
                raise s.error(name, f"max {hi:g} is below min {lo:g}")
            _check_factor_values(s, name, [lo, hi])
            ranges[name] = (lo, hi)
            continue
        values = value if isinstance(value, list) else [value]
        if not values or not all(isinstance(v, (int, float)) and not isinstance(v, bool) and math.isfinite(v)
                                 for v in values):
            raise s.error(name, "must be a number, a list of finite numbers, or {min, max}")
        _check_factor_values(s, name, values)
        out[name] = tuple(float(v) for v in values)
    s.close()
    return out, ranges


def _check_factor_values(s: Section, name: str, values: list[float]) -> None:
    if name != "mass_error" and min(values) < 0.0:
        raise s.error(name, f"must not be negative, got {min(values):g}")
    if name == "link_loss" and max(values) >= 1.0:
        raise s.error(name, "a loss fraction must be below 1")
    if name == "mass_error" and min(values) <= -1.0:
        raise s.error(name, "a mass error must be above -1 (no vehicle)")


def _digest(parts: Iterable[bytes]) -> str:
    h = hashlib.sha1()
    for p in parts:
        h.update(p)
        h.update(b"\0")
    return h.hexdigest()


def _fingerprint(spec: CampaignSpec) -> str:
    """What every run of this campaign shares: the project's version, the vehicle's, the law's and the gains' file
    contents, the rate, the hold, the error bound and a torque output. (Files these files name, e.g. weight tables,
    are not read here; nor is the code between two versions: start a new table after changing either.)"""
    from offboard import __version__

    files = [spec.vehicle_config, spec.controller_config] + ([spec.gains] if spec.gains else [])
    return _digest([p.read_bytes() for p in files]
                   + [json.dumps([__version__, spec.rate_hz, spec.hold_s, spec.max_error_m]
                                 + ([spec.output] if spec.output != "attitude" else [])).encode()])


def _mission_digest(spec: CampaignSpec, mission: Path) -> str:
    """The mission file's contents and those of every data file it reads (a CSV reference's table)."""
    return _digest([f.read_bytes() for f in mission_files(Path(spec.source).parent / mission)])


def scenarios(spec: CampaignSpec) -> list[tuple[tuple[str, float], ...]]:
    """Every scenario of the campaign, in a fixed order: factor values in ``FACTORS`` order, neutral where the
    campaign does not vary a factor."""
    names = list(FACTORS)
    if spec.sampling == "grid":
        axes = [spec.factors.get(n, (FACTORS[n].neutral,)) for n in names]
        return [tuple(zip(names, combo, strict=True)) for combo in itertools.product(*axes)]
    rng = np.random.default_rng(spec.sampling_seed)
    out = []
    for _ in range(spec.samples):
        values = []
        for n in names:
            if n in spec.ranges:
                lo, hi = spec.ranges[n]
                values.append(float(rng.uniform(lo, hi)))
            elif n in spec.factors:
                v = spec.factors[n]
                values.append(float(v[int(rng.integers(len(v)))]))
            else:
                values.append(FACTORS[n].neutral)
        out.append(tuple(zip(names, values, strict=True)))
    return out


def expand(spec: CampaignSpec) -> list[Run]:
    """Every run: missions × scenarios × controllers × seeds, indexed in that order."""
    runs = []
    index = 0
    for mission in spec.missions:
        mission_fp = _mission_digest(spec, mission)
        for scenario in scenarios(spec):
            for controller in spec.controllers:
                for seed in range(spec.seeds):
                    key = json.dumps([spec.fingerprint, mission_fp, controller, [[k, _json_number(v)]
                                                                                 for k, v in scenario], seed])
                    runs.append(Run(index, controller, str(mission), scenario, seed,
                                    hashlib.sha1(key.encode()).hexdigest()[:16]))
                    index += 1
    return runs


def _json_number(v: float) -> float | str:
    return "nan" if math.isnan(v) else v


FlightFunction = Callable[[CampaignSpec, Run], Mapping[str, Any]]
