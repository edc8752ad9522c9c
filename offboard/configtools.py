"""Helpers for reading YAML into typed, validated parameters with one-line errors naming the key.

Every loader in the project (``offboard.config``, ``sim_bridge.config``) builds on these so that a wrong
key, a wrong shape or a bad value always reads ``<file>: <dotted.key>: <what is wrong>``.
"""

from __future__ import annotations

import difflib
import math
from collections.abc import Iterable, Mapping
from pathlib import Path
from typing import Any

import numpy as np
import yaml

# The checkout the package runs from (an editable install): the shipped configurations are under configs/.
REPO_ROOT = Path(__file__).resolve().parents[1]


class ConfigError(ValueError):
    """A configuration problem; ``str()`` is one line naming the file and the dotted key."""

    def __init__(self, source: str, key: str, problem: str) -> None:
        self.source, self.key, self.problem = source, key, problem
        where = f"{source}: {key}" if key else source
        super().__init__(f"{where}: {problem}")


def load_yaml(path: str | Path) -> dict[str, Any]:
    """Read a YAML mapping; missing file, unreadable or non-mapping content raise ``ConfigError``."""
    p = Path(path)
    try:
        text = p.read_text(encoding="utf-8")
    except FileNotFoundError:
        raise ConfigError(str(p), "", "file not found") from None
    except UnicodeDecodeError as exc:
        raise ConfigError(str(p), "", f"not a YAML text file (byte 0x{exc.object[exc.start]:02x} at offset "
                                      f"{exc.start} is not UTF-8)") from None
    except OSError as exc:
        raise ConfigError(str(p), "", f"cannot read ({exc.strerror or exc})") from None
    try:
        data = yaml.safe_load(text)
    except yaml.YAMLError as exc:
        mark = getattr(exc, "problem_mark", None)
        where = f" at line {mark.line + 1}" if mark is not None else ""
        raise ConfigError(str(p), "", f"invalid YAML{where}") from None
    if data is None:
        data = {}
    if not isinstance(data, dict):
        raise ConfigError(str(p), "", "top level must be a mapping")
    return data


class Section:
    """A view on one mapping of a config, that knows its file and dotted path and which keys were read.

    ``close()`` raises on any key that no reader asked for (an unknown or misspelt key); ``expect(names)``
    raises on any key outside ``names`` at once. A missing required key's error also names the keys here that
    look like a misspelling of it, so that an unknown key is reported even when a required key is missing.
    """

    def __init__(self, data: Mapping[str, Any] | None, source: str, path: str = "") -> None:
        if data is None:
            data = {}
        if not isinstance(data, Mapping):
            raise ConfigError(source, path or "<root>", "must be a mapping")
        self.data, self.source, self.path = data, source, path
        self._read: set[str] = set()

    def key(self, name: str) -> str:
        return f"{self.path}.{name}" if self.path else name

    def error(self, name: str, problem: str) -> ConfigError:
        return ConfigError(self.source, self.key(name), problem)

    def has(self, name: str) -> bool:
        return name in self.data

    def expect(self, names: Iterable[str]) -> None:
        """Declare every key this section may hold: raises at once on any other (an unknown or misspelt key)."""
        allowed = set(names)
        unknown = [str(k) for k in self.data if k not in allowed]
        if unknown:
            raise self.error(unknown[0], "unknown key" + _suggestion(unknown[0], allowed))

    def raw(self, name: str, default: Any = ...) -> Any:
        self._read.add(name)
        if name not in self.data:
            if default is ...:
                unread = [str(k) for k in self.data if k not in self._read]
                alike = difflib.get_close_matches(name, unread, n=3, cutoff=0.6)
                hint = f" (unknown key here: {', '.join(alike)})" if alike else ""
                raise self.error(name, "missing" + hint)
            return default
        return self.data[name]

    def section(self, name: str, required: bool = False) -> Section:
        value = self.raw(name, ... if required else None)
        return Section(value, self.source, self.key(name))

    def number(self, name: str, default: Any = ..., *, positive: bool = False, min_value: float | None = None,
               max_value: float | None = None) -> float:
        value = self.raw(name, default)
        if isinstance(value, bool) or not isinstance(value, (int, float)):
            raise self.error(name, f"must be a number, got {type(value).__name__}")
        value = float(value)
        if not math.isfinite(value):
            raise self.error(name, "must be finite")
        if positive and value <= 0.0:
            raise self.error(name, f"must be > 0, got {value:g}")
        if min_value is not None and value < min_value:
            raise self.error(name, f"must be >= {min_value:g}, got {value:g}")
        if max_value is not None and value > max_value:
            raise self.error(name, f"must be <= {max_value:g}, got {value:g}")
        return value

    def integer(self, name: str, default: Any = ..., *, min_value: int | None = None) -> int:
        value = self.raw(name, default)
        if isinstance(value, bool) or not isinstance(value, int):
            raise self.error(name, f"must be an integer, got {type(value).__name__}")
        if min_value is not None and value < min_value:
            raise self.error(name, f"must be >= {min_value}, got {value}")
        return value

    def boolean(self, name: str, default: Any = ...) -> bool:
        value = self.raw(name, default)
        if not isinstance(value, bool):
            raise self.error(name, f"must be true or false, got {value!r}")
        return value

    def string(self, name: str, default: Any = ..., *, choices: Iterable[str] | None = None) -> str:
        value = self.raw(name, default)
        if not isinstance(value, str):
            raise self.error(name, f"must be a string, got {type(value).__name__}")
        if choices is not None:
            options = list(choices)
            if value not in options:
                raise self.error(name, f"must be one of {', '.join(options)}, got {value!r}")
        return value

    def vector(self, name: str, size: int, default: Any = ...) -> np.ndarray:
        value = self.raw(name, default)
        arr = _as_float_array(value, self.error(name, f"must be a list of {size} numbers"))
        if arr.shape != (size,):
            raise self.error(name, f"must have {size} elements, got shape {arr.shape}")
        return arr

    def matrix(self, name: str, size: int, default: Any = ..., *, positive_definite: bool = False) -> np.ndarray:
        """A (size, size) matrix from a scalar (times I), a list of ``size`` diagonal entries, or a full matrix."""
        value = self.raw(name, default)
        arr = _as_float_array(value, self.error(name, "must be a number, a diagonal list or a matrix"))
        if arr.ndim == 0:
            arr = float(arr) * np.eye(size)
        elif arr.shape == (size,):
            arr = np.diag(arr)
        elif arr.shape != (size, size):
            raise self.error(name, f"must be a scalar, {size} diagonal entries or {size}x{size}, got shape {arr.shape}")
        if positive_definite and not is_positive_definite(arr):
            raise self.error(name, "must be symmetric positive definite")
        return arr

    def close(self) -> None:
        unknown = [k for k in self.data if k not in self._read]
        if unknown:
            raise self.error(str(unknown[0]), "unknown key" + _suggestion(str(unknown[0]), self._read))


def _suggestion(name: str, known: Iterable[str]) -> str:
    alike = difflib.get_close_matches(name, sorted(known), n=1, cutoff=0.6)
    return f" (did you mean {alike[0]}?)" if alike else ""


def _as_float_array(value: Any, err: ConfigError) -> np.ndarray:
    if isinstance(value, bool):
        raise err
    try:
        arr = np.asarray(value, dtype=float)
    except (TypeError, ValueError):
        raise err from None
    if not np.all(np.isfinite(arr)):
        raise err
    return arr


def is_positive_definite(a: np.ndarray, tol: float = 0.0) -> bool:
    """True when ``a`` is symmetric and its smallest eigenvalue exceeds ``tol``."""
    if not np.allclose(a, a.T, rtol=0.0, atol=1e-12 * max(1.0, float(np.max(np.abs(a))))):
        return False
    return bool(np.min(np.linalg.eigvalsh(a)) > tol)
