"""Control laws from outside the project (plug-ins): found, checked and wrapped (no rclpy).

A plug-in is a class named ``module:Class`` (a dotted module importable from the current
directory or ``sys.path``) or ``path/to/file.py:Class``. It implements the interface of
docs/control-laws.md::

    PARAMETERS = {"kp": (2.0e8, "gain [N/m]"), ...}   # optional: its own parameters, declared
    def __init__(self, context: LawContext, params: dict): ...
    def reset(self) -> None: ...                      # back to the initial state
    def update(self, sample: LawSample) -> forces     # [N] per magnet (primary) / per link (secondary)
    def linear_model(self) -> StateSpace | (A, B, C, D, inputs)   # optional (maglev_control.law_models)

:class:`PluginController` wraps one instance behind the project's controller interface
(``answer(sample)``), so the controller node, the numeric path and the sweeps run it as they
run the lag-lead and the skyhook. It hands the law the same :class:`LawSample` in every
runner (float64 arrays, ``time = step * T``), so a deterministic law gives bit-identical
results over DDS and in process. A sample the law cannot be given (wrong lengths, NaN/Inf)
raises :class:`SensorSampleError`; an exception in ``update`` or forces that are not
``n`` finite numbers raise :class:`LawError` (event ``law_failed``): the step gets no
command and the plant counts it (docs/faults.md), never a traceback or a silent zero.

Problems found before a run (missing module, class or method, unknown parameters, a
constructor that raises, a bad linear model) are :class:`PluginError` (a ParameterError:
exit 2 naming what is wrong and what was expected). A law's identity (``identity``: its
module and the sha256 of its source file) goes into the run config and into a sweep
point's key, so results of an edited law are never reused; ``law_sources`` and
``install_sources`` carry the source to Dask workers that do not have the file.
"""
from __future__ import annotations

import hashlib
import importlib
import importlib.util
import inspect
import math
import os
import sys
import types
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Iterable, Mapping, NamedTuple

import numpy as np

from maglev_sim.finite import all_finite
from maglev_sim.parameters import ParameterError, did_you_mean, short_repr

from .controllers import SensorSampleError, check_channel

LAW_CHANNELS = ("primary", "secondary")
PARAMETER_KINDS = (float, int, bool, str)
INTERFACE = ("the interface of docs/control-laws.md: __init__(context, params), reset(), update(sample) -> forces "
             "[N], optionally PARAMETERS = {name: (default, description)} and linear_model()")
_SHA_ATTR = "__maglev_law_sha256__"   # set on a module installed from its source (a Dask worker)


class PluginError(ParameterError):
    """A plug-in law that cannot be used (the message names it and what was expected)."""


class LawError(SensorSampleError):
    """A plug-in's ``update`` raised or returned something that is not the forces: no command for the step."""

    code = "law_failed"


@dataclass(frozen=True)
class LawContext:
    """What a law is built for. SI units; arrays per magnet j = i*N + n (maglev_sim.consist)."""

    channel: str              # "primary" (forces per magnet) | "secondary" (forces per link)
    control_period: float     # T [s]
    nominal_air_gap: float    # [m]
    n_cars: int               # M
    magnets_per_car: int      # N

    @property
    def n_magnets(self) -> int:
        """M*N: the number of forces a command carries (one per magnet / per secondary link)."""
        return self.n_cars * self.magnets_per_car


class LawSample(NamedTuple):
    """One sensor sample as a law sees it (the SuspensionSensors fields; float64 arrays, copies)."""

    step: int                          # k: the sample answered (the command carries it)
    time: float                        # k * T [s]
    air_gap: np.ndarray                # [m] per magnet
    magnet_acceleration: np.ndarray    # [m/s^2] per magnet
    body_acceleration: np.ndarray      # [m/s^2] per car
    guideway_deflection: np.ndarray    # [m] per magnet
    pitch_rate: np.ndarray | None = None   # [rad/s] per car, nose up +: the gyro (a secondary law of a run
                                           # with pitch; else None)


@dataclass(frozen=True)
class PluginSource:
    """Where a plug-in's module is: ``text`` as given (a file path made absolute)."""

    text: str
    module: str
    cls: str
    file: str       # the module's source file ('' if it has none)
    root: str       # the sys.path entry it was found under ('' for a file path)
    sha256: str     # of the source file's bytes

    def identity(self) -> dict[str, str]:
        """The law's identity: what a sweep key and the run config hold."""
        return {"law": self.text, "module": self.module, "class": self.cls, "sha256": self.sha256}


# ------------------------------------------------------------------ finding and importing
def _split(text: str, where: str) -> tuple[str, str]:
    if not isinstance(text, str) or text.count(":") != 1 or not all(part.strip() for part in text.split(":")):
        raise PluginError(f"{where} = {short_repr(text)}: expected module:Class (e.g. examples.pd_law:PDLaw) or "
                          "path/to/file.py:Class")
    module, cls = (part.strip() for part in text.split(":"))
    if not cls.isidentifier():
        raise PluginError(f"{where} = {short_repr(text)}: {cls!r} is not a class name: expected module:Class")
    return module, cls


def _sha256_file(path: str) -> str:
    try:
        return hashlib.sha256(Path(path).read_bytes()).hexdigest()
    except OSError:
        return ""


def _loaded_sha256(module: types.ModuleType) -> str:
    """The sha256 of the source a loaded module was made from (recorded when it was loaded)."""
    return getattr(module, _SHA_ATTR, "") or _sha256_file(getattr(module, "__file__", "") or "")


def _current_sha256(module: types.ModuleType) -> str:
    """The sha256 of a loaded module's file as it is now (as installed where there is no file)."""
    f = getattr(module, "__file__", "") or ""
    return _sha256_file(f) if f and Path(f).is_file() else getattr(module, _SHA_ATTR, "")


def file_module_name(path: Path) -> str:
    """The name a plug-in loaded from a file is registered under (not a name of the project or the stdlib)."""
    return f"_maglev_law_{path.stem}"


def locate(text: str, law_path: str = "", where: str = "law") -> PluginSource:
    """Find a plug-in's module without running its code where possible. Raises PluginError."""
    module, cls = _split(text, where)
    if module.endswith(".py") or "/" in module or os.sep in module:
        path = Path(module).expanduser().resolve()
        name = file_module_name(path)
        if not path.is_file():
            loaded = sys.modules.get(name)   # installed from its source on a worker without the file
            if loaded is not None:
                return PluginSource(f"{path}:{cls}", name, cls, str(path), "", _current_sha256(loaded))
            raise PluginError(f"{where} = {short_repr(text)}: no file {path}: expected path/to/file.py:Class of a "
                              "Python file")
        return PluginSource(f"{path}:{cls}", name, cls, str(path), "", _sha256_file(str(path)))
    loaded = sys.modules.get(module)
    if loaded is not None:
        return PluginSource(text, module, cls, getattr(loaded, "__file__", "") or "", law_path,
                            _current_sha256(loaded))
    roots = [r for r in (law_path, os.getcwd()) if r]
    try:
        with _on_path(roots):
            spec = importlib.util.find_spec(module)
    except (ImportError, ValueError) as err:
        spec, why = None, f" ({type(err).__name__}: {err})"
    else:
        why = ""
    if spec is None:
        raise PluginError(f"{where} = {short_repr(text)}: no module {module!r}{why} (looked in "
                          f"{', '.join(roots)} and sys.path): expected module:Class of an importable module, or "
                          "path/to/file.py:Class")
    origin = spec.origin if spec.origin not in (None, "built-in", "frozen") else ""
    return PluginSource(text, module, cls, origin or "", _root_of(origin, module) if origin else "",
                        _sha256_file(origin) if origin else "")


def _root_of(origin: str, module: str) -> str:
    """The directory that holds the top-level package of ``module`` (its sys.path entry)."""
    p = Path(origin).resolve()
    if p.name == "__init__.py":
        p = p.parent
    return str(p.parents[len(module.split(".")) - 1])


class _on_path:
    """Put directories at the end of sys.path while a module is found or imported; the ones
    a plug-in was found under stay (a plug-in may import its siblings later)."""

    def __init__(self, roots: Iterable[str]) -> None:
        self.added = [r for r in roots if r and r not in sys.path]

    def __enter__(self) -> None:
        sys.path.extend(self.added)

    def __exit__(self, *exc: Any) -> None:
        for r in self.added:
            if r in sys.path:
                sys.path.remove(r)


def load(source: PluginSource, where: str = "law") -> type:
    """Import the plug-in's module (again if its file changed since it was loaded) and return
    its class, checked (``check_interface``). Raises PluginError (the module's own import
    error included, without a traceback)."""
    mod = sys.modules.get(source.module)
    if mod is not None and source.sha256 and _loaded_sha256(mod) != source.sha256 and Path(source.file).is_file():
        del sys.modules[source.module]   # edited since: load it anew
        mod = None
    try:
        if mod is not None:
            pass
        elif not source.root and source.file:        # a file path
            spec = importlib.util.spec_from_file_location(source.module, source.file)
            mod = importlib.util.module_from_spec(spec)
            sys.modules[source.module] = mod
            try:
                spec.loader.exec_module(mod)
            except BaseException:
                del sys.modules[source.module]
                raise
        else:
            if source.root and source.root not in sys.path:
                sys.path.append(source.root)
            mod = importlib.import_module(source.module)
        if not getattr(mod, _SHA_ATTR, ""):
            setattr(mod, _SHA_ATTR, source.sha256 or _sha256_file(getattr(mod, "__file__", "") or ""))
    except Exception as err:  # noqa: BLE001 - the user's module: any error is a bad plug-in
        raise PluginError(f"{where} = {short_repr(source.text)}: importing {source.module} raised "
                          f"{type(err).__name__}: {err}: expected a module that imports") from None
    cls = getattr(mod, source.cls, None)
    if cls is None:
        names = [n for n, v in vars(mod).items() if inspect.isclass(v) and not n.startswith("_")]
        raise PluginError(f"{where} = {short_repr(source.text)}: module {source.module} has no class {source.cls!r}"
                          + did_you_mean(source.cls, names) + f": expected one of its classes {names}")
    if not inspect.isclass(cls):
        raise PluginError(f"{where} = {short_repr(source.text)}: {source.module}.{source.cls} is a "
                          f"{type(cls).__name__}, not a class: expected a class with {INTERFACE}")
    check_interface(cls, source.text, where)
    return cls


def check_interface(cls: type, text: str, where: str = "law") -> None:
    """The class has reset() and update(sample), takes (context, params), and declares its
    parameters as {name: (default, description)}. Raises PluginError."""
    for name, args in (("update", 1), ("reset", 0)):
        method = getattr(cls, name, None)
        if not callable(method):
            raise PluginError(f"{where} = {short_repr(text)}: {cls.__name__} has no {name}() method: expected "
                              f"{INTERFACE}")
        if not _takes(method, args + 1):
            raise PluginError(f"{where} = {short_repr(text)}: {cls.__name__}.{name} does not take "
                              f"{'(self, sample)' if args else '(self)'}: expected {INTERFACE}")
    if not _takes(cls, 2):
        raise PluginError(f"{where} = {short_repr(text)}: {cls.__name__}(context, params) cannot be called with "
                          f"two arguments: expected {INTERFACE}")
    declared_parameters(cls, text, where)


def _takes(fn: Any, n: int) -> bool:
    """Whether ``fn`` can be called with ``n`` positional arguments (``self`` included for methods)."""
    try:
        sig = inspect.signature(fn)
    except (TypeError, ValueError):
        return True   # a builtin or C method: assume it can
    params = list(sig.parameters.values())
    positional = [p for p in params if p.kind in (p.POSITIONAL_ONLY, p.POSITIONAL_OR_KEYWORD)]
    if any(p.kind == p.VAR_POSITIONAL for p in params):
        return len([p for p in positional if p.default is p.empty]) <= n
    required = [p for p in positional if p.default is p.empty]
    return len(required) <= n <= len(positional)


def declared_parameters(cls: type, text: str = "", where: str = "law") -> dict[str, tuple[Any, str]]:
    """The class's PARAMETERS as {name: (default, description)}. Raises PluginError."""
    raw = getattr(cls, "PARAMETERS", {}) or {}
    if not isinstance(raw, Mapping):
        raise PluginError(f"{where} = {short_repr(text)}: {cls.__name__}.PARAMETERS is a {type(raw).__name__}: "
                          "expected a mapping {name: (default, description)}")
    out: dict[str, tuple[Any, str]] = {}
    for name, entry in raw.items():
        ok = (isinstance(name, str) and name.isidentifier() and isinstance(entry, (tuple, list)) and len(entry) == 2
              and type(entry[0]) in PARAMETER_KINDS and isinstance(entry[1], str))
        if not ok:
            raise PluginError(f"{where} = {short_repr(text)}: {cls.__name__}.PARAMETERS[{name!r}] = "
                              f"{short_repr(entry)}: expected (default, description) with a number, true/false or "
                              "string default")
        if isinstance(entry[0], float) and not math.isfinite(entry[0]):
            raise PluginError(f"{where} = {short_repr(text)}: {cls.__name__}.PARAMETERS[{name!r}] default "
                              f"{entry[0]!r}: expected a finite number")
        out[name] = (entry[0], entry[1])
    return out


def check_parameters(cls: type, text: str, given: Mapping[str, Any], where: str) -> dict[str, Any]:
    """The law's parameter values: its declared defaults with ``given`` over them, each of the
    default's type (an integer for a float is taken as the float). Raises PluginError."""
    declared = declared_parameters(cls, text, where)
    values = {name: default for name, (default, _) in declared.items()}
    for key, value in (given or {}).items():
        if key not in declared:
            raise PluginError(f"{where}: unknown key {short_repr(key)}" + did_you_mean(str(key), list(declared))
                              + f": {text} declares {list(declared) or 'no parameters'}")
        default = declared[key][0]
        if isinstance(default, float) and isinstance(value, int) and not isinstance(value, bool):
            value = float(value)
        if type(value) is not type(default) or (isinstance(value, float) and not math.isfinite(value)):
            what = {float: "a finite number", int: "an integer", bool: "true or false", str: "a string"}[type(default)]
            raise PluginError(f"{where}.{key} = {short_repr(value)}: expected {what} ({declared[key][1]})")
        values[key] = value
    return values


def build_law(cls: type, text: str, context: LawContext, params: Mapping[str, Any], where: str = "law") -> Any:
    """An instance of the law, reset. Raises PluginError when its constructor or reset raises."""
    try:
        law = cls(context, dict(params))
        law.reset()
    except Exception as err:  # noqa: BLE001 - the user's code
        raise PluginError(f"{where} = {short_repr(text)}: {cls.__name__}(context, {dict(params)}) raised "
                          f"{type(err).__name__}: {err}: expected a law these parameters construct") from None
    return law


# ------------------------------------------------------------------ the controller wrapper
class PluginController:
    """A plug-in law behind the project's controller interface: ``answer(sample)`` -> forces."""

    def __init__(self, cls: type, text: str, context: LawContext, params: Mapping[str, Any]) -> None:
        self.text, self.context = text, context
        self.law = build_law(cls, text, context, params)
        self._n, self._cars, self._period = context.n_magnets, context.n_cars, context.control_period

    def _pitch_rate(self, sample: Any) -> np.ndarray | None:
        """The sample's gyro (a copy) for a secondary law, else None: the graph's secondary node pairs
        it with the sample (maglev_control.controller_node_base), the primary has no gyro."""
        rate = getattr(sample, "pitch_rate", None)
        if rate is None or self.context.channel != "secondary":
            return None
        return check_channel("pitch_rate", rate, self._cars).copy()

    def answer(self, sample: Any) -> list[float]:
        """Forces [N] for a sample with the SuspensionSensors fields. Raises SensorSampleError
        (a sample it cannot be given) or LawError (the law failed on it)."""
        n, step = self._n, int(sample.step)
        s = LawSample(step, step * self._period, check_channel("air_gap", sample.air_gap, n).copy(),
                      check_channel("magnet_acceleration", sample.magnet_acceleration, n).copy(),
                      check_channel("body_acceleration", sample.body_acceleration, self._cars).copy(),
                      check_channel("guideway_deflection", sample.guideway_deflection, n).copy(),
                      self._pitch_rate(sample))
        try:
            out = self.law.update(s)
        except Exception as err:  # noqa: BLE001 - the user's code: a counted event, not a traceback
            raise LawError(f"{self.text}: update() raised {type(err).__name__}: {err} on the sample of step {step}: "
                           "no command for this step") from None
        try:
            forces = np.asarray(out, dtype=float)
        except (TypeError, ValueError):
            forces = None
        if forces is None or forces.shape != (n,):
            raise LawError(f"{self.text}: update() returned {short_repr(out)} on the sample of step {step}: expected "
                           f"{n} force(s) [N], one per {'magnet' if self.context.channel == 'primary' else 'link'}")
        if not all_finite(forces):
            raise LawError(f"{self.text}: update() returned NaN/Inf {forces.tolist()} on the sample of step {step}: "
                           "expected finite forces [N]: no command for this step")
        return forces.tolist()

    def reset(self) -> None:
        self.law.reset()


# ------------------------------------------------------------------ sweeps: identity and source
def law_identities(config: Mapping[str, Any]) -> dict[str, dict[str, str]]:
    """{channel: identity} of a resolved run config's plug-in laws ({} without plug-ins)."""
    out = {}
    for channel in LAW_CHANNELS:
        text = config.get(f"{channel}_law") or ""
        if text:
            out[channel] = locate(text, where=f"{channel}_law").identity()
    return out


def law_sources(configs: Iterable[Mapping[str, Any] | None]) -> dict[str, dict[str, str]]:
    """{module: {source, sha256, file}} of the plug-ins the configs use: what a worker without
    the files needs (``install_sources``). Only a plug-in's own file is carried."""
    out: dict[str, dict[str, str]] = {}
    for config in configs:
        for channel in LAW_CHANNELS:
            text = (config or {}).get(f"{channel}_law") or ""
            if not text:
                continue
            src = locate(text, where=f"{channel}_law")
            if src.module not in out and src.file and Path(src.file).is_file():
                out[src.module] = {"source": Path(src.file).read_bytes().decode("utf-8"), "sha256": src.sha256,
                                   "file": src.file}
    return out


def install_sources(sources: Mapping[str, Mapping[str, str]] | None) -> None:
    """Make the plug-ins' modules importable here from their source (a Dask worker): a module
    already loaded with the same source hash is kept. Raises PluginError on a hash mismatch."""
    for name, src in (sources or {}).items():
        have = sys.modules.get(name)
        if have is not None and _loaded_sha256(have) == src["sha256"]:
            continue
        if hashlib.sha256(src["source"].encode("utf-8")).hexdigest() != src["sha256"]:
            raise PluginError(f"plug-in {name}: the source sent does not match its sha256 {src['sha256'][:12]}")
        mod = types.ModuleType(name)
        mod.__file__ = src["file"]
        setattr(mod, _SHA_ATTR, src["sha256"])
        sys.modules[name] = mod
        try:
            exec(compile(src["source"], src["file"], "exec"), mod.__dict__)   # noqa: S102 - the user's plug-in
        except Exception as err:  # noqa: BLE001
            del sys.modules[name]
            raise PluginError(f"plug-in {name}: its module raised {type(err).__name__}: {err} when loaded on this "
                              "worker") from None
