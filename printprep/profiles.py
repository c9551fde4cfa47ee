"""Printer profiles: the only reader of ``profiles/`` (bundled) and the user's profile folder.

A profile is a TOML file, one printer per file; see profiles/README.md for the keys.
``load_profile(name_or_path)`` resolves inheritance and checks every key and type,
naming the file, the key and what was expected when something is wrong.
"""

from __future__ import annotations

import os
import tomllib
from dataclasses import asdict, dataclass
from importlib import resources
from pathlib import Path
from typing import Any

import numpy as np

from printprep.errors import InputError

__all__ = ["PrinterProfile", "load_profile", "list_profiles", "user_profile_dir", "SCHEMA_VERSION", "CHECK_DEFAULTS"]

SCHEMA_VERSION = 1
FORMATS = ("3mf", "stl-binary", "stl-ascii")

# key -> (type(s), required after inheritance)
_NUMBER = (int, float)
_KEYS: dict[str, tuple[Any, bool]] = {
    "schema_version": (int, True),
    "inherits": (str, False),
    "abstract": (bool, False),
    "name": (str, True),
    "vendor": (str, True),
    "model": (str, True),
    "printable_area_mm": ("polygon", True),
    "max_height_mm": (_NUMBER, True),
    "excluded_areas_mm": ("polygons", False),
    "origin": (("corner", "center"), True),
    "nozzle_diameters_mm": ("numbers", True),
    "default_layer_height_mm": (_NUMBER, True),
    "min_wall_mm": (_NUMBER, False),
    "preferred_formats": ("formats", True),
    "clearance_mm": (_NUMBER, True),
    "overhang_angle_deg": (_NUMBER, True),
    "source": (str, True),
    "material": ("table", True),
    "checks": ("table", False),
}
# [checks]: the printer checks' thresholds (printprep/printer.py), each with its default
_CHECK_KEYS: dict[str, tuple[Any, bool]] = {
    "thin_wall_warn_share": (_NUMBER, False),
    "thin_wall_fail_share": (_NUMBER, False),
    "undrawable_fail_share": (_NUMBER, False),
    "min_contact_ratio": (_NUMBER, False),
}
CHECK_DEFAULTS = {
    "thin_wall_warn_share": 0.01,  # more of the surface thinner than the minimum wall: a warning
    "thin_wall_fail_share": 0.25,  # more than this: the part is mostly too thin for the printer, a fail
    "undrawable_fail_share": 0.02,  # more of the surface thinner than the nozzle: walls a slicer drops, a fail
    "min_contact_ratio": 0.1,  # sqrt(bed contact area) / height under this: it may tip over, a warning
}
_MATERIAL_KEYS: dict[str, tuple[Any, bool]] = {
    "name": (str, True),
    "density_g_cm3": (_NUMBER, True),
    "filament_diameter_mm": (_NUMBER, True),
}


@dataclass(frozen=True)
class PrinterProfile:
    id: str
    name: str
    vendor: str
    model: str
    printable_area_mm: tuple[tuple[float, float], ...]
    max_height_mm: float
    excluded_areas_mm: tuple[tuple[tuple[float, float], ...], ...]
    origin: str
    nozzle_diameters_mm: tuple[float, ...]
    default_layer_height_mm: float
    min_wall_mm: float
    preferred_formats: tuple[str, ...]
    clearance_mm: float
    overhang_angle_deg: float
    material_name: str
    density_g_cm3: float
    filament_diameter_mm: float
    source: str
    path: str
    thin_wall_warn_share: float = CHECK_DEFAULTS["thin_wall_warn_share"]
    thin_wall_fail_share: float = CHECK_DEFAULTS["thin_wall_fail_share"]
    undrawable_fail_share: float = CHECK_DEFAULTS["undrawable_fail_share"]
    min_contact_ratio: float = CHECK_DEFAULTS["min_contact_ratio"]

    @property
    def nozzle_mm(self) -> float:
        return self.nozzle_diameters_mm[0]

    @property
    def area(self) -> np.ndarray:
        return np.asarray(self.printable_area_mm, dtype=float)

    @property
    def bed_centre(self) -> np.ndarray:
        a = self.area
        return (a.min(axis=0) + a.max(axis=0)) / 2.0

    def to_dict(self) -> dict[str, Any]:
        return asdict(self)


def user_profile_dir() -> Path:
    base = os.environ.get("XDG_CONFIG_HOME") or str(Path.home() / ".config")
    return Path(base) / "printprep" / "profiles"


def _bundled_root() -> Any:
    """The bundled profiles: package data of an installed copy, else the checkout's profiles/."""
    try:
        return resources.files("printprep.profiles_data")
    except ModuleNotFoundError:  # running from a source checkout, where profiles/ is not inside the package
        return Path(__file__).resolve().parent.parent / "profiles"


def _bundled() -> dict[str, Any]:
    root = _bundled_root()
    return {p.name[:-5]: p for p in root.iterdir() if p.name.endswith(".toml")}


def _user() -> dict[str, Path]:
    folder = user_profile_dir()
    return {p.stem: p for p in sorted(folder.glob("*.toml"))} if folder.is_dir() else {}


def list_profiles() -> list[tuple[str, str, str]]:
    """(name, where, printer name) of every available profile, user ones shadowing bundled."""
    out = []
    names = {**{k: "bundled" for k in _bundled()}, **{k: "user" for k in _user()}}
    for name in sorted(names):
        src = _locate(name)[0]
        if _read(src, name).get("abstract") is True:
            out.append((name, names[name], "base profile (for inherits)"))
            continue
        try:
            prof = load_profile(name)
            out.append((name, names[name], prof.name))
        except InputError as exc:
            out.append((name, names[name], f"invalid: {exc}"))
    return out


def _read(source: Any, label: str) -> dict[str, Any]:
    try:
        text = source.read_text(encoding="utf-8")
    except (OSError, UnicodeDecodeError) as exc:
        raise InputError(f"profile {label}: cannot be read ({exc})") from exc
    try:
        return tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        raise InputError(f"profile {label}: not valid TOML ({exc})") from exc


def _locate(name: str) -> tuple[Any, str]:
    user, bundled = _user(), _bundled()
    if name in user:
        return user[name], str(user[name])
    if name in bundled:
        return bundled[name], f"{name}.toml (bundled)"
    known = ", ".join(sorted(set(user) | set(bundled)))
    raise InputError(f"no printer profile {name!r}; known profiles: {known} (or give a .toml path)")


def load_profile(name_or_path: str | Path) -> PrinterProfile:
    """A bundled or user profile by name, or a TOML file by path, with inheritance applied."""
    text = str(name_or_path)
    if text.endswith(".toml") or os.sep in text:
        path = Path(text)
        if not path.is_file():
            raise InputError(f"profile {path}: no such file")
        data, label, pid = _read(path, str(path)), str(path), path.stem
    else:
        src, label = _locate(text)
        data, pid = _read(src, label), text
    if data.get("abstract") is True:
        raise InputError(f"profile {label} is a base profile for others to inherit; choose a printer (printprep profiles list)")
    chain = [label]
    merged = dict(data)
    seen = {pid}
    while "inherits" in data:
        parent = data["inherits"]
        if not isinstance(parent, str) or os.sep in parent or parent.endswith(".toml"):
            raise InputError(f"profile {label}: key 'inherits' must be a profile name (not a path), got {parent!r}")
        if parent in seen:
            raise InputError(f"profile {label}: 'inherits' loops through {parent!r}")
        seen.add(parent)
        src, plabel = _locate(parent)
        data = _read(src, plabel)
        _check_keys(data, plabel, complete=False)
        chain.append(plabel)
        base = dict(data)
        base_mat = dict(base.get("material", {}))
        base_mat.update(merged.get("material", {}))
        base_checks = dict(base.get("checks", {}))
        base_checks.update(merged.get("checks", {}))
        base.update(merged)
        if base_mat:
            base["material"] = base_mat
        if base_checks:
            base["checks"] = base_checks
        merged = base
    merged.pop("inherits", None)
    merged.pop("abstract", None)
    _check_keys(data if len(chain) == 1 else merged, label, complete=True)
    return _build(merged, pid, label)


def _type_ok(value: Any, kind: Any) -> bool:
    if kind == "polygon":
        return isinstance(value, list) and len(value) >= 3 and all(
            isinstance(p, list) and len(p) == 2 and all(isinstance(c, _NUMBER) and not isinstance(c, bool) for c in p) for p in value
        )
    if kind == "polygons":
        return isinstance(value, list) and all(_type_ok(p, "polygon") for p in value)
    if kind == "numbers":
        return isinstance(value, list) and len(value) >= 1 and all(isinstance(c, _NUMBER) and not isinstance(c, bool) and c > 0 for c in value)
    if kind == "formats":
        return isinstance(value, list) and len(value) >= 1 and all(v in FORMATS for v in value)
    if kind == "table":
        return isinstance(value, dict)
    if isinstance(kind, tuple) and kind and isinstance(kind[0], str):
        return value in kind
    if kind is bool:
        return isinstance(value, bool)
    return isinstance(value, kind) and not isinstance(value, bool)


def _expected(kind: Any) -> str:
    names = {
        "polygon": "a list of at least three [x, y] number pairs",
        "polygons": "a list of polygons ([[x, y], ...])",
        "numbers": "a list of positive numbers",
        "formats": f"a list of {', '.join(FORMATS)}",
        "table": "a table",
    }
    if isinstance(kind, str):
        return names[kind]
    if isinstance(kind, tuple) and kind and isinstance(kind[0], str):
        return " or ".join(repr(k) for k in kind)
    if kind == _NUMBER:
        return "a number"
    return {str: "a string", int: "an integer", bool: "true or false"}.get(kind, str(kind))


def _check_keys(data: dict[str, Any], label: str, *, complete: bool) -> None:
    for key, value in data.items():
        if key not in _KEYS:
            raise InputError(f"profile {label}: unknown key {key!r}; expected one of {', '.join(_KEYS)}")
        kind, _ = _KEYS[key]
        if not _type_ok(value, kind):
            raise InputError(f"profile {label}: key {key!r} must be {_expected(kind)}, got {value!r}")
    for key, value in data.get("material", {}).items():
        if key not in _MATERIAL_KEYS:
            raise InputError(f"profile {label}: unknown key 'material.{key}'; expected one of {', '.join(_MATERIAL_KEYS)}")
        if not _type_ok(value, _MATERIAL_KEYS[key][0]):
            raise InputError(f"profile {label}: key 'material.{key}' must be {_expected(_MATERIAL_KEYS[key][0])}, got {value!r}")
    for key, value in data.get("checks", {}).items():
        if key not in _CHECK_KEYS:
            raise InputError(f"profile {label}: unknown key 'checks.{key}'; expected one of {', '.join(_CHECK_KEYS)}")
        if not _type_ok(value, _CHECK_KEYS[key][0]) or value < 0:
            raise InputError(f"profile {label}: key 'checks.{key}' must be a number >= 0, got {value!r}")
    if complete:
        for key, (_, required) in _KEYS.items():
            if required and key not in data:
                raise InputError(f"profile {label}: missing key {key!r} ({_expected(_KEYS[key][0])})")
        for key, (_, required) in _MATERIAL_KEYS.items():
            if required and key not in data["material"]:
                raise InputError(f"profile {label}: missing key 'material.{key}'")
        if data["schema_version"] != SCHEMA_VERSION:
            raise InputError(f"profile {label}: schema_version {data['schema_version']} is not supported (expected {SCHEMA_VERSION})")


def _build(d: dict[str, Any], pid: str, label: str) -> PrinterProfile:
    area = tuple((float(x), float(y)) for x, y in d["printable_area_mm"])
    a = np.asarray(area)
    signed = 0.5 * np.sum(a[:, 0] * np.roll(a[:, 1], -1) - np.roll(a[:, 0], -1) * a[:, 1])
    if abs(signed) <= 0:
        raise InputError(f"profile {label}: key 'printable_area_mm' is a polygon with no area")
    for key in ("max_height_mm", "default_layer_height_mm", "clearance_mm"):
        if d[key] < 0 or (key != "clearance_mm" and d[key] == 0):
            raise InputError(f"profile {label}: key {key!r} must be positive, got {d[key]!r}")
    nozzles = tuple(float(n) for n in d["nozzle_diameters_mm"])
    return PrinterProfile(
        id=pid,
        name=d["name"],
        vendor=d["vendor"],
        model=d["model"],
        printable_area_mm=area,
        max_height_mm=float(d["max_height_mm"]),
        excluded_areas_mm=tuple(tuple((float(x), float(y)) for x, y in poly) for poly in d.get("excluded_areas_mm", [])),
        origin=d["origin"],
        nozzle_diameters_mm=nozzles,
        default_layer_height_mm=float(d["default_layer_height_mm"]),
        min_wall_mm=float(d.get("min_wall_mm", 2.0 * nozzles[0])),
        preferred_formats=tuple(d["preferred_formats"]),
        clearance_mm=float(d["clearance_mm"]),
        overhang_angle_deg=float(d["overhang_angle_deg"]),
        material_name=d["material"]["name"],
        density_g_cm3=float(d["material"]["density_g_cm3"]),
        filament_diameter_mm=float(d["material"]["filament_diameter_mm"]),
        source=d["source"],
        path=label,
        **{key: float(d.get("checks", {}).get(key, default)) for key, default in CHECK_DEFAULTS.items()},
    )
