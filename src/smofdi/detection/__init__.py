"""Fault detection, isolation and estimation from observer signals."""

from .calibration import (
    INITIAL_SPREAD,
    calibrate,
    calibrated_scheme,
    calibration_scenarios,
    random_initial_state,
)
from .decision import Alarm, Threshold, calibrate_threshold, decide
from .estimation import FaultEstimate, estimate_fault
from .isolation import Isolation, isolate
from .metrics import RunMetrics, run_metrics, summarise
from .residuals import evaluate, injection_residual, moving_rms, output_residual, unmatched_residual
from .scheme import DetectorSettings, Diagnosis, FDIScheme, ResidualDetector, build_scheme

__all__ = ["Alarm", "Threshold", "calibrate_threshold", "decide", "FaultEstimate",
           "estimate_fault", "Isolation", "isolate", "RunMetrics", "run_metrics", "summarise",
           "evaluate", "injection_residual", "moving_rms", "output_residual", "unmatched_residual",
           "DetectorSettings", "Diagnosis", "FDIScheme", "ResidualDetector", "build_scheme",
           "INITIAL_SPREAD", "random_initial_state", "calibration_scenarios", "calibrate",
           "calibrated_scheme"]
