"""What the printer can print: the printer-aware checks of the verdict, shared by `validate --profile`,
`export`, `run`, `report` and `batch`.

Each check has a figure, the threshold it is held to (from the profile's nozzle, layer height, minimum
wall and ``[checks]`` table, profiles/README.md) and a status: pass, warn or fail. A fail makes the part
not printable (exit 3); a warning is printed and kept in the report.

- ``size``: a part whose largest dimension is under SMALL_NOZZLES nozzle widths is implausible for an
  FFF printer: most likely a file in other units. Which unit (cm, inches, metres) would bring it to a
  plausible size for the bed is named, with the option that says so (as PrusaSlicer asks whether a small
  object was defined in inches or metres). Under 2 nozzle widths in its smallest dimension, or a volume
  under a few extruded lines, the nozzle cannot draw it at all: a fail, unless the user set the units or
  the scale, or gave ``--accept-small``.
- ``thin_walls``: the surface thinner than the profile's minimum wall, from the wall-thickness rays:
  a warning with where and how much; a fail above the profile's share, or where more than a few percent
  of it is thinner than the nozzle (a slicer drops such walls without a word).
- ``bed_contact``: the area the part stands on against its height; a part that would tip over or need a
  brim gets a warning naming the orientation (``--orient``) that stands it better.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass
from typing import Any

import numpy as np

from printprep.mesh import Mesh, face_areas, face_normals
from printprep.profiles import PrinterProfile

__all__ = ["PrinterCheck", "printer_checks", "measure_walls", "size_checks", "wall_check", "contact_check", "UNIT_FACTORS", "THICKNESS_FACES"]

THICKNESS_FACES = 50_000  # walls are measured on a copy with at most this many faces (2,000 rays: 20 s on 490k faces, 1 s on 50k)
SMALL_NOZZLES = 10.0  # a largest dimension under this many nozzle widths is implausibly small (4 mm on a 0.4 mm nozzle)
DRAWABLE_NOZZLES = 2.0  # a smallest dimension under this many nozzle widths cannot be drawn at all
LINES = 3  # a volume under this many extruded lines (nozzle x layer x 10 nozzle widths each) cannot be drawn
UNIT_FACTORS = {"cm": 10.0, "in": 25.4, "m": 1000.0}  # mm per unit, the units a file may have been written in


@dataclass
class PrinterCheck:
    name: str
    status: str  # "pass", "warn" or "fail"
    figure: float | None
    threshold: float | None
    unit: str
    detail: str
    advice: str = ""

    @property
    def passed(self) -> bool:
        return self.status != "fail"

    def to_dict(self) -> dict[str, Any]:
        return asdict(self)


def printer_checks(
    placed: Mesh, profile: PrinterProfile, *, thickness: dict[str, Any] | None, units_given: bool = False,
    accept_small: bool = False, orientation: str = "as-is",
) -> list[PrinterCheck]:
    """Every printer check of a part placed on the bed (``thickness``: ``analysis.thickness`` of it, or None
    when the walls could not be measured). ``units_given``: the user set ``--units`` or ``--scale``."""
    checks = size_checks(placed, profile, units_given=units_given, accept_small=accept_small)
    if thickness is not None:
        checks.append(wall_check(thickness, profile))
    contact = contact_check(placed, profile, orientation=orientation)
    if contact is not None:
        checks.append(contact)
    return checks


def measure_walls(placed: Mesh, profile: PrinterProfile) -> dict[str, Any] | None:
    """``analysis.thickness`` of a placed closed part, on a copy of at most THICKNESS_FACES faces (as the report's)."""
    from printprep.analysis import thickness
    from printprep.report.pictures import picture_mesh

    try:
        return thickness(picture_mesh(placed, THICKNESS_FACES, keep_topology=True), min_wall_mm=profile.min_wall_mm)
    except Exception:  # noqa: BLE001 - a part whose walls cannot be measured gets no wall check, not a crash
        return None


def size_checks(placed: Mesh, profile: PrinterProfile, *, units_given: bool, accept_small: bool) -> list[PrinterCheck]:
    nozzle, layer = profile.nozzle_mm, profile.default_layer_height_mm
    size = placed.extents
    largest, smallest = float(size.max()), float(size.min())
    volume = abs(placed.volume)
    small = SMALL_NOZZLES * nozzle
    drawable = DRAWABLE_NOZZLES * nozzle
    min_volume = LINES * nozzle * layer * 10 * nozzle
    forgiven = units_given or accept_small
    hint = _unit_hint(size, profile) if largest < small else ""
    out = []
    if smallest < drawable or volume < min_volume:
        status = "warn" if forgiven else "fail"
        out.append(PrinterCheck(
            "size", status, smallest, drawable, "mm",
            f"{size[0]:.3g} x {size[1]:.3g} x {size[2]:.3g} mm, {volume:.3g} mm^3: under {drawable:g} mm (2 nozzle widths) "
            f"or {min_volume:.2g} mm^3 ({LINES} extruded lines), the nozzle cannot draw it",
            (hint + "; " if hint else "") + "or --accept-small to go on",
        ))
    elif largest < small:
        out.append(PrinterCheck(
            "size", "warn", largest, small, "mm",
            f"{size[0]:.3g} x {size[1]:.3g} x {size[2]:.3g} mm is implausibly small for {profile.name}",
            hint,
        ))
    else:
        out.append(PrinterCheck("size", "pass", largest, small, "mm", f"{size[0]:.4g} x {size[1]:.4g} x {size[2]:.4g} mm"))
    return out


def _unit_hint(size: np.ndarray, profile: PrinterProfile) -> str:
    """The units that would bring a small part to a plausible size on this bed, with the option for each."""
    bed = profile.area.max(axis=0) - profile.area.min(axis=0)
    room = np.array([*bed, profile.max_height_mm])
    fits = []
    for unit, factor in UNIT_FACTORS.items():
        scaled = size * factor
        if scaled.max() >= SMALL_NOZZLES * profile.nozzle_mm and (np.sort(scaled) <= np.sort(room)).all():
            fits.append(f"in {'inches' if unit == 'in' else 'centimetres' if unit == 'cm' else 'metres'} it would be "
                        f"{scaled[0]:.3g} x {scaled[1]:.3g} x {scaled[2]:.3g} mm (--units {unit})")
    if not fits:
        return "check the file's units, or scale it (--scale)"
    return "if the file is " + "; ".join(fits) + ", or --scale"


def wall_check(thickness: dict[str, Any], profile: PrinterProfile) -> PrinterCheck:
    """Thin walls against the profile's minimum wall and its ``[checks]`` shares."""
    wall, nozzle = profile.min_wall_mm, profile.nozzle_mm
    depth = np.asarray(thickness["thickness_mm"], float)
    valid = np.isfinite(depth)
    n = max(int(valid.sum()), 1)
    thin = float((valid & (depth < wall)).sum() / n)
    undrawable = float((valid & (depth < nozzle)).sum() / n)
    where = "; ".join(f"{s['samples']} samples near {s['center_mm']} (thinnest {s['min_mm']:.2f} mm)" for s in thickness["thin_spots"][:3])
    thinnest = thickness.get("min_mm")
    detail = (f"{thin:.1%} of the surface is thinner than the {wall:g} mm minimum wall, {undrawable:.1%} thinner than the "
              f"{nozzle:g} mm nozzle" + (f", the thinnest {thinnest:.2f} mm" if thinnest is not None else "") + (f": {where}" if where and thin > 0 else ""))
    if undrawable > profile.undrawable_fail_share or thin > profile.thin_wall_fail_share:
        status = "fail"
    elif thin > profile.thin_wall_warn_share:
        status = "warn"
    else:
        status = "pass"
    return PrinterCheck("thin_walls", status, thin, profile.thin_wall_fail_share, "share of the surface", detail,
                        "" if status == "pass" else "thicken the part there, scale it up (--scale), or use a finer nozzle")


def contact_area(placed: Mesh, tolerance_mm: float, down: np.ndarray | None = None) -> float:
    """Area of the faces the part would stand on with ``down`` (a unit vector; default -z) pointing at the bed:
    facing down, within ``tolerance_mm`` of its lowest point along ``down``."""
    down = np.array([0.0, 0.0, -1.0]) if down is None else np.asarray(down, float)
    n = face_normals(placed.vertices, placed.faces)
    area = face_areas(placed.vertices, placed.faces)
    facing = np.divide(n @ down, 2 * area, out=np.zeros(len(n)), where=area > 0)
    depth = placed.vertices @ down  # how far down each vertex lies
    lowest = depth.max()
    on = (depth[placed.faces].min(axis=1) >= lowest - tolerance_mm) & (facing > 0.9)
    return float(area[on].sum())


def contact_check(placed: Mesh, profile: PrinterProfile, *, orientation: str = "as-is") -> PrinterCheck | None:
    """The bed contact against the height: sqrt(contact area) / height under the profile's ``min_contact_ratio``
    is a warning, with the orientation that stands the part better, if one does. The other orientations are
    judged along their down direction, without moving the part (2 s to 0.4 s on a 540k-face part)."""
    from scipy.spatial import ConvexHull, QhullError

    from printprep.export import ORIENTATIONS, orient

    height = float(placed.extents[2])
    if height <= 0:
        return None
    tol = profile.default_layer_height_mm
    contact = contact_area(placed, tol)
    ratio = float(np.sqrt(contact) / height)
    limit = profile.min_contact_ratio
    if ratio >= limit:
        return PrinterCheck("bed_contact", "pass", ratio, limit, "sqrt(contact area) / height", f"{ratio:.2f}")
    better = []
    try:
        hull = Mesh(placed.vertices, ConvexHull(placed.vertices).simplices)  # what orient looks at, without the rest
    except QhullError:
        hull = None
    for how in ORIENTATIONS:
        if hull is None or how in ("as-is", orientation):
            continue
        down = orient(hull, how)[:3, :3].T @ np.array([0.0, 0.0, -1.0])  # the part's direction that goes down
        other_height = float(np.ptp(placed.vertices @ down))
        other_ratio = np.sqrt(contact_area(placed, tol, down)) / max(other_height, 1e-300)
        if other_ratio > max(ratio, limit):
            better.append(f"--orient {how} ({other_ratio:.2f})")
    return PrinterCheck(
        "bed_contact", "warn", ratio, limit, "sqrt(contact area) / height",
        f"the part stands on {contact:.3g} mm^2 and is {height:.3g} mm tall (ratio {ratio:.2f}, under {limit:g}): "
        "it may tip over or need a brim",
        ("stand it better with " + " or ".join(better)) if better else "add a brim in the slicer",
    )
