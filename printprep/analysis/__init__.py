"""Printability analyses for the QA report: wall thickness, overhangs, deviation from the scan."""

from printprep.analysis.deviation import deviation
from printprep.analysis.overhang import overhang
from printprep.analysis.thickness import thickness

__all__ = ["deviation", "overhang", "thickness"]
