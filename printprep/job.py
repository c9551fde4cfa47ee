"""What one job is asked to do (``Job``) and what it gave (``JobResult``): the data that
``pipeline.run_job`` fills in and ``report`` and ``batch`` read."""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from printprep.export import not_fitting_message
from printprep.io import Cloud
from printprep.mca import MCAResult
from printprep.mesh import Mesh
from printprep.printer import PrinterCheck
from printprep.profiles import PrinterProfile
from printprep.repair import RepairReport
from printprep.validate import Validation

__all__ = ["Job", "JobResult", "Progress"]

Progress = Callable[[str], None]


@dataclass
class Job:
    input: Path
    profile: PrinterProfile
    out_dir: Path
    units: str = "mm"
    scale: float = 1.0
    alpha: str = "auto"
    max_points: int | None = None
    voxel: float | None = None
    thickness: float | None = None
    orientation: str = "as-is"
    scale_to_fit: bool = False
    report: bool = True
    pictures: bool = True
    export: bool = True
    reference_cloud: Path | None = None
    report_path: Path | None = None
    command: str = ""
    formats: tuple[str, ...] | None = None  # None: the profile's preferred formats
    accept_truncated: bool = False  # go on with what a truncated file holds (else exit 4)
    base: bool = False  # a cloud scanned from one side is made a relief with a flat back (else not printable)
    base_normal: tuple[float, float, float] | None = None  # the direction the relief faces (None: fitted to the opening)
    shell: float | None = None  # mm: a cloud with an opening becomes a shell this thick behind its scanned surface
    accept_small: bool = False  # a part too small for the nozzle is a warning, not a fail
    cleaning: dict[str, Any] = field(default_factory=dict)  # mca.cleaning.clean_points's options for a cloud
    smooth: bool | None = None  # clouds: smooth the points before meshing (None: if the cloud reads as noisy)
    simplify: bool = True  # simplify the part to ``tolerance`` (or to ``max_faces``)
    tolerance: float | None = None  # mm; None: simplify.printer_tolerance(profile)
    max_faces: int | None = None
    shown_as: str | None = None  # the input's name in the outputs when the job reads a copy of it (batch --send-inputs)
    input_sha256: str | None = None  # the input's SHA-256 when the caller has it (else computed for the sidecar)


@dataclass
class JobResult:
    job: Job
    mesh: Mesh
    cloud: Cloud | None
    mca: MCAResult | None
    repair: RepairReport | None
    validation: Validation
    placement: Any
    written: list[Path] = field(default_factory=list)
    timings: dict[str, float] = field(default_factory=dict)
    input_info: dict[str, Any] = field(default_factory=dict)
    warnings: list[str] = field(default_factory=list)
    printer: list[PrinterCheck] = field(default_factory=list)  # what the printer can print (printer.py)

    @property
    def printable(self) -> bool:
        return self.validation.printable and self.placement.fits and all(c.passed for c in self.printer)

    @property
    def verdict(self) -> str:
        failed = [c.name for c in self.validation.failed] + [c.name for c in self.printer if not c.passed]
        if failed:
            return "not printable: " + ", ".join(failed)
        if not self.placement.fits:
            return "does not fit: " + not_fitting_message(self.placement, self.job.profile)
        return "printable"
