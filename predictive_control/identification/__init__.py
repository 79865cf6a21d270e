"""Identification: the passive joints and a payload from measured motion.

Reads records of motion (``track`` results, CSV logs), writes the differentiator's q' and
q'', solves the equation of motion's rows for the springs' k, c, q_rest and a link's mass
(or inertia) by weighted least squares with intervals, and puts the values back into the
model (a robot, a URDF). An excitation motion (multi-sine references tracked by a PD on
the plant) makes them observable.

The stage comes after ``sim/`` (it reads its results and runs its plants) and before
``viz/`` (which plots its fit).
"""

from .estimates import Estimate, FitSeries, IdentificationResult
from .identify import identify
from .record_csv import read_record_csv, write_record_csv
from .records import MotionRecord, read_record, record_from_result
from .regressor import Parameters

__all__ = [
    "Estimate",
    "FitSeries",
    "IdentificationResult",
    "MotionRecord",
    "Parameters",
    "identify",
    "read_record",
    "read_record_csv",
    "record_from_result",
    "write_record_csv",
]
