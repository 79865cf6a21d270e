"""Identification: the passive joints and a payload from measured motion.

Reads records of motion (``track`` results, CSV logs), writes the differentiator's q' and
q'', solves the equation of motion's rows for the springs' k, c, q_rest and a link's mass
(or inertia) by weighted least squares with intervals, and puts the values back into the
model (a robot, a URDF). An excitation motion (multi-sine references tracked by a PD on
the plant) makes them observable.

The stage comes after ``sim/`` (it reads its results and runs its plants) and before
``viz/`` (which plots its fit).
"""

from .estimates import Estimate, IdentificationResult
from .excitation import ExcitationSettings, run_excitation
from .fit_series import FitSeries
from .identify import identify
from .record_csv import read_record_csv, write_record_csv
from .records import MotionRecord, record_from_result
from .regressor import Parameters
from .report import describe, summary
from .robot_file import write_identified_urdf
from .sources import read_record, robot_of_result

__all__ = [
    "Estimate",
    "ExcitationSettings",
    "FitSeries",
    "IdentificationResult",
    "MotionRecord",
    "Parameters",
    "describe",
    "identify",
    "read_record",
    "read_record_csv",
    "record_from_result",
    "robot_of_result",
    "run_excitation",
    "summary",
    "write_identified_urdf",
    "write_record_csv",
]
