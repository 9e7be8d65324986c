"""Parameter sets of the study, loaded from ``config/tr06_study.yaml``.

All values are SI: kg, N/m, N s/m, 1/s, m, m/s. Each dataclass validates itself on
construction and raises :class:`ParameterError` naming the offending field, so a bad
value stops a node or a script at start-up instead of producing NaN later.
"""
from __future__ import annotations

import dataclasses
import difflib
import functools
import math
import reprlib
from dataclasses import dataclass, field, fields
from importlib import resources
from pathlib import Path
from types import MappingProxyType
from typing import Any, Iterable, Mapping

import yaml

STUDY_FILE = "tr06_study.yaml"


class ParameterError(ValueError):
    """A parameter is missing, of the wrong type, or outside its physical range."""


def check_period(value: Any, name: str = "control_period") -> float:
    """A control period T [s]: finite and > 0 (the one check; every class that takes a period
    calls it). Returns it as a float; raises ParameterError naming ``name``."""
    if isinstance(value, bool) or not isinstance(value, (int, float)) or not (math.isfinite(value) and value > 0):
        raise ParameterError(f"{name} = {short_repr(value)}: expected a finite value > 0 s")
    return float(value)


_SHORT = reprlib.Repr()
_SHORT.maxlevel, _SHORT.maxlist, _SHORT.maxtuple, _SHORT.maxdict, _SHORT.maxstring, _SHORT.maxother = 3, 6, 6, 6, 60, 60


def short_repr(value: Any) -> str:
    """repr() of a value cut to a readable length (lists, mappings and strings shortened with
    '...'): what error messages show of a bad value, however large it is."""
    return _SHORT.repr(value)


def did_you_mean(value: str, candidates: Iterable[str]) -> str:
    """`` (did you mean 'x'?)`` with the candidate nearest to a misspelt ``value``, or ''
    (every "unknown key / not a choice" message of the project ends with it)."""
    hint = difflib.get_close_matches(str(value), [str(c) for c in candidates], n=1)
    return f" (did you mean {short_repr(hint[0])}?)" if hint else ""


def _is_number(value: Any) -> bool:
    return isinstance(value, (int, float)) and not isinstance(value, bool)


def _check_positive(owner: str, name: str, value: Any) -> float:
    try:
        number = float(value)
    except (TypeError, ValueError):
        raise ParameterError(f"{owner}.{name} = {short_repr(value)}: expected a number") from None
    if not math.isfinite(number) or number <= 0.0:
        raise ParameterError(f"{owner}.{name} = {short_repr(value)}: expected a finite value > 0")
    return number


def _check_non_negative(owner: str, name: str, value: Any) -> float:
    try:
        number = float(value)
    except (TypeError, ValueError):
        raise ParameterError(f"{owner}.{name} = {short_repr(value)}: expected a number") from None
    if not math.isfinite(number) or number < 0.0:
        raise ParameterError(f"{owner}.{name} = {short_repr(value)}: expected a finite value >= 0")
    return number


class _Validated:
    """Mixin: coerce every float field and check its range in ``__post_init__``."""

    _non_negative: tuple[str, ...] = ()

    def __post_init__(self) -> None:
        owner = type(self).__name__
        for f in fields(self):  # type: ignore[arg-type]
            if f.type not in ("float", float):
                continue
            check = _check_non_negative if f.name in self._non_negative else _check_positive
            object.__setattr__(self, f.name, check(owner, f.name, getattr(self, f.name)))

    @classmethod
    def from_mapping(cls, values: Mapping[str, Any], where: str = ""):
        """Build from a mapping; unknown keys are an error (they are usually typos)."""
        known = {f.name for f in fields(cls)}  # type: ignore[arg-type]
        unknown = sorted(set(values) - known)
        if unknown:
            raise ParameterError(
                f"{where or cls.__name__}: unknown key(s) {unknown}; expected some of {sorted(known)}")
        return cls(**dict(values))

    def replace(self, **changes: Any):
        """A copy with some fields changed (validated again)."""
        return dataclasses.replace(self, **changes)  # type: ignore[type-var]

    def as_dict(self) -> dict[str, Any]:
        return dataclasses.asdict(self)  # type: ignore[call-overload]


@dataclass(frozen=True)
class VehicleParameters(_Validated):
    """Two-degree-of-freedom vehicle of Fig. 18 (Table 2, TR06)."""

    primary_mass: float          # m_p [kg]
    secondary_mass: float        # m_s [kg]
    primary_damping: float       # c_p [N s/m]
    secondary_damping: float     # c_s [N s/m]
    primary_stiffness: float     # k_p [N/m]
    secondary_stiffness: float   # k_s [N/m]
    _non_negative = ("primary_damping", "secondary_damping")


@dataclass(frozen=True)
class PrimaryControlParameters(_Validated):
    """Lag-lead law F = -K (s + a)/(s + b) y_p of Section 3.5."""

    gain: float    # K [N/m]
    zero: float    # a [1/s]
    pole: float    # b [1/s]
    _non_negative = ("gain",)


@dataclass(frozen=True)
class SecondaryControlParameters(_Validated):
    """Skyhook law F = -c_sky * dy_s/dt of Section 3.6."""

    skyhook_damping: float  # c_sky [N s/m]
    _non_negative = ("skyhook_damping",)


@dataclass(frozen=True)
class RoughnessParameters(_Validated):
    """Guideway roughness S(w) = A v / w^2 of Eq. 44."""

    amplitude: float  # A [m]
    speed: float      # v [m/s]


@dataclass(frozen=True)
class BeamRatioVehicle(_Validated):
    """Section 2.5's nondimensional 2-DOF vehicle (Figs. 3-5), one car on one magnet, whose
    masses and springs follow from the beam it runs on (Eq. 5's definitions, N = 1):
    m_p + m_s = mass_ratio m L, m_p = primary_secondary m_s, omega_p = omega_1 / beam_primary,
    omega_s = secondary_primary omega_p, k = m omega^2, c = 2 zeta m omega; ``modal_damping``
    is the zeta_n of the beam the case is defined on (a run's default)."""

    mass_ratio: float                # (m_p + m_s) / (m L) [-]
    primary_secondary: float         # m_p / m_s [-]
    beam_primary: float              # omega_1 / omega_p [-]
    secondary_primary: float         # omega_s / omega_p [-]
    primary_damping_ratio: float     # zeta_p [-]
    secondary_damping_ratio: float   # zeta_s [-]
    modal_damping: float             # zeta_n [-] of the beam
    _non_negative = ("primary_damping_ratio", "secondary_damping_ratio", "modal_damping")

    def vehicle(self, span_length: float, bending_stiffness: float, mass_per_length: float) -> VehicleParameters:
        """The per-car VehicleParameters on a simply supported span of length L [m], EI [N m^2],
        m [kg/m] (omega_1 = (pi/L)^2 sqrt(EI/m))."""
        omega_1 = (math.pi / span_length) ** 2 * math.sqrt(bending_stiffness / mass_per_length)
        total = self.mass_ratio * mass_per_length * span_length
        m_s = total / (1.0 + self.primary_secondary)
        m_p = total - m_s
        w_p = omega_1 / self.beam_primary
        w_s = self.secondary_primary * w_p
        return VehicleParameters(primary_mass=m_p, secondary_mass=m_s, primary_stiffness=m_p * w_p ** 2,
                                 secondary_stiffness=m_s * w_s ** 2,
                                 primary_damping=2.0 * self.primary_damping_ratio * m_p * w_p,
                                 secondary_damping=2.0 * self.secondary_damping_ratio * m_s * w_s)


#: what a ``vehicle_parameters`` override's ``values_per`` may say (VehicleSet.override)
OVERRIDE_READINGS = ("car", "magnet")


@dataclass(frozen=True)
class VehicleSet:
    """A named vehicle parameter set of the study file and how its values map onto a car
    with N magnets.

    ``values_per``:
        "car"     the values describe one car on one lumped magnet/bogie (Table 2, the
                  2-DOF TR06): ``reference_magnets`` is 1.
        "magnet"  the values are per magnet and per secondary link of a car with
                  ``reference_magnets`` magnets (Table 1: N = 8; Eqs. 1-4 sum c_s, k_s
                  over the N links of a car).
    With N magnets per car, ``per_magnet(N)`` keeps the car's totals (the study's Figs.
    6-8 hold the total force constant as N changes): the primary and secondary masses of
    the magnets, stiffnesses and dampings per magnet/link are scaled by
    reference_magnets / N (for Table 2: each magnet m_p/N, k_p/N, c_p/N; each link k_s/N,
    c_s/N); m_s stays per car. For N = reference_magnets the values are used as they are.
    """

    name: str
    vehicle: VehicleParameters
    values_per: str = "car"
    reference_magnets: int = 1          # N the per-magnet values are given for
    car_length: float = 25.0            # [m]
    intercar_stiffness: float = 0.0     # k_v [N/m]
    intercar_damping: float = 0.0       # c_v [N s/m]
    from_beam: BeamRatioVehicle | None = None   # built from the run's beam (section25): ``on_beam``

    def __post_init__(self) -> None:
        if self.values_per not in ("car", "magnet"):
            raise ParameterError(f"vehicle set {short_repr(self.name)}: values_per = {short_repr(self.values_per)}: "
                                 "expected 'car' or 'magnet'")
        if not isinstance(self.reference_magnets, int) or self.reference_magnets < 1 \
                or (self.values_per == "car" and self.reference_magnets != 1):
            raise ParameterError(f"vehicle set {short_repr(self.name)}: reference_magnets = {short_repr(self.reference_magnets)}: "
                                 "expected an integer >= 1 (1 for values per car)")
        object.__setattr__(self, "car_length", _check_positive(self.name, "car_length", self.car_length))
        for name in ("intercar_stiffness", "intercar_damping"):
            object.__setattr__(self, name, _check_non_negative(self.name, name, getattr(self, name)))

    def on_beam(self, span_length: float, bending_stiffness: float, mass_per_length: float) -> "VehicleSet":
        """This set on a beam (a set built from the beam gets its vehicle from it; others are as they are)."""
        if self.from_beam is None:
            return self
        return dataclasses.replace(self, vehicle=self.from_beam.vehicle(span_length, bending_stiffness,
                                                                        mass_per_length))

    def describe(self) -> str:
        """How this set's values are read, in words (for messages)."""
        if self.values_per == "car":
            return f"vehicle = {self.name} (values per car)"
        return f"vehicle = {self.name} (values per magnet / link of a car with N = {self.reference_magnets})"

    def override(self, vehicle: VehicleParameters, changes: Mapping[str, Any], magnets_per_car: int
                 ) -> VehicleParameters:
        """``vehicle`` (in this set's reading) with a ``vehicle_parameters`` override applied.

        ``changes`` holds VehicleParameters fields and ``values_per``: 'car' (the car's totals:
        m_p, c_p, k_p summed over its N magnets, c_s, k_s over its N links, m_s the body) or
        'magnet' (each magnet's / link's own values at this run's N = ``magnets_per_car``;
        m_s per car either way). The values are converted to this set's reading, so
        ``per_magnet(N)`` of the result is what the run uses. ``values_per`` may be left out
        only where both readings agree (a per-car set, N = 1). Raises ParameterError."""
        values = {k: v for k, v in changes.items() if k != "values_per"}
        reading = changes.get("values_per")
        if reading is None and values:
            if self.values_per == "car" and magnets_per_car == 1:
                reading = "car"
            else:
                raise ParameterError(
                    f"vehicle_parameters = {short_repr(dict(changes))} with {self.describe()} and magnets_per_car = "
                    f"{magnets_per_car}: the values read as the car's totals and as each magnet's differ: expected "
                    "values_per: car (m_p, c_p, k_p summed over the car's N magnets, c_s, k_s over its N links, m_s "
                    "the body) or values_per: magnet (each magnet's / link's own values at this N; m_s per car)")
        if reading is not None and reading not in OVERRIDE_READINGS:
            raise ParameterError(f"vehicle_parameters.values_per = {short_repr(reading)}: expected one of "
                                 f"{list(OVERRIDE_READINGS)}" + did_you_mean(str(reading), OVERRIDE_READINGS))
        if not values:
            return vehicle
        # one magnet's share of the car in this set's reading is 1 / reference_magnets
        if reading == "car":
            scale = 1.0 / self.reference_magnets
        else:
            scale = magnets_per_car / self.reference_magnets
        scaled = {k: (float(v) if k == "secondary_mass" else float(v) * scale) if _is_number(v) else v
                  for k, v in values.items()}
        return vehicle.replace(**scaled)

    def per_magnet(self, magnets_per_car: int, vehicle: VehicleParameters | None = None) -> VehicleParameters:
        """The per-magnet / per-link parameters for N = ``magnets_per_car`` (of ``vehicle``,
        default this set's own values, e.g. a design's adjusted TR06 suspension)."""
        v = vehicle if vehicle is not None else self.vehicle
        if magnets_per_car == self.reference_magnets:
            return v
        if self.reference_magnets == 1:
            n = float(magnets_per_car)
            return v.replace(primary_mass=v.primary_mass / n, primary_damping=v.primary_damping / n,
                             primary_stiffness=v.primary_stiffness / n, secondary_damping=v.secondary_damping / n,
                             secondary_stiffness=v.secondary_stiffness / n)
        r = self.reference_magnets / magnets_per_car
        return v.replace(primary_mass=v.primary_mass * r, primary_damping=v.primary_damping * r,
                         primary_stiffness=v.primary_stiffness * r, secondary_damping=v.secondary_damping * r,
                         secondary_stiffness=v.secondary_stiffness * r)


@dataclass(frozen=True)
class StudyParameters:
    """Everything the study fixes, as read from the study file."""

    vehicle: VehicleParameters
    primary_control: PrimaryControlParameters
    secondary_control: SecondaryControlParameters
    roughness: RoughnessParameters
    passive_adjustment_poles: tuple[complex, ...] = field(default_factory=tuple)
    vehicle_sets: Mapping[str, VehicleSet] = field(default_factory=dict)  # read-only (cached)

    def as_dict(self) -> dict[str, Any]:
        return {
            "vehicle": self.vehicle.as_dict(),
            "primary_control": self.primary_control.as_dict(),
            "secondary_control": self.secondary_control.as_dict(),
            "roughness": self.roughness.as_dict(),
            "passive_adjustment_poles": [[p.real, p.imag] for p in self.passive_adjustment_poles],
        }


def study_file() -> Path:
    """Path of the study parameter file shipped with the package."""
    return Path(str(resources.files("maglev_sim") / "config" / STUDY_FILE))


def load_study_parameters(path: str | Path | None = None) -> StudyParameters:
    """Load and validate a study parameter file (default: the TR06 study file; read once
    per process and cached, the file is part of the installed package).

    Raises:
        ParameterError: a section or key is missing, unknown, or out of range.
        FileNotFoundError: ``path`` does not exist.
    """
    if path is None:
        return _default_study()
    return _load_study(Path(path))


@functools.lru_cache(maxsize=1)
def _default_study() -> StudyParameters:
    return _load_study(study_file())


def _load_study(path: Path) -> StudyParameters:
    with open(path, encoding="utf-8") as stream:
        raw = yaml.safe_load(stream)
    if not isinstance(raw, dict):
        raise ParameterError(f"{path}: expected a YAML mapping at top level")
    sections = {
        "vehicle": VehicleParameters,
        "primary_control": PrimaryControlParameters,
        "secondary_control": SecondaryControlParameters,
        "roughness": RoughnessParameters,
    }
    built: dict[str, Any] = {}
    for key, cls in sections.items():
        if not isinstance(raw.get(key), dict):
            raise ParameterError(f"{path}: section '{key}' missing or not a mapping")
        built[key] = cls.from_mapping(raw[key], where=f"{path}:{key}")
    poles = []
    for item in raw.get("passive_adjustment_poles", []) or []:
        if not (isinstance(item, (list, tuple)) and len(item) == 2):
            raise ParameterError(
                f"{path}: passive_adjustment_poles entry {short_repr(item)}: expected [real, imag]")
        poles.append(complex(float(item[0]), float(item[1])))
    sets = {"table2": VehicleSet("table2", built["vehicle"], "car")}
    for name, raw_set in (raw.get("vehicle_sets") or {}).items():
        if not isinstance(raw_set, dict):
            raise ParameterError(f"{path}: vehicle_sets.{name}: expected a mapping")
        extra = {k: raw_set[k] for k in ("values_per", "reference_magnets", "car_length", "intercar_stiffness",
                                         "intercar_damping") if k in raw_set}
        values = {k: v for k, v in raw_set.items() if k not in extra}
        if "built_from_beam" in values:   # section25: the vehicle follows from the study file's beam
            ratios = BeamRatioVehicle.from_mapping(values.pop("built_from_beam") or {},
                                                   where=f"{path}:vehicle_sets.{name}.built_from_beam")
            if values:
                raise ParameterError(f"{path}: vehicle_sets.{name}: {sorted(values)} beside built_from_beam: expected "
                                     "the ratios only (the values follow from the beam)")
            beam = raw.get("guideway") or {}
            vehicle = ratios.vehicle(float(beam["span_length"]), float(beam["bending_stiffness"]),
                                     float(beam["mass_per_length"]))
            sets[name] = VehicleSet(name, vehicle, from_beam=ratios, **extra)
            continue
        sets[name] = VehicleSet(name, VehicleParameters.from_mapping(values, where=f"{path}:vehicle_sets.{name}"),
                                **extra)
    return StudyParameters(passive_adjustment_poles=tuple(poles), vehicle_sets=MappingProxyType(sets), **built)
