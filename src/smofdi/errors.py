"""Exception hierarchy of smofdi.

Every error is also a standard exception (``ValueError`` or ``RuntimeError``), so callers
that do not know smofdi can still catch it.
"""

__all__ = [
    "SmofdiError",
    "ConfigError",
    "TrimError",
    "DesignError",
    "ConditionError",
    "LMIError",
]


class SmofdiError(Exception):
    """Base class of every smofdi error."""


class ConfigError(SmofdiError, ValueError):
    """A data or configuration file (coefficients, vehicle, campaign) is malformed."""


class TrimError(SmofdiError, RuntimeError):
    """No equilibrium was found in the coefficient set's valid range."""


class DesignError(SmofdiError, ValueError):
    """A controller or observer cannot be designed for the given system."""


class ConditionError(DesignError):
    """An existence condition of the sliding mode observer fails.

    Attributes
    ----------
    condition : str
        Short name of the condition (``"rank"``, ``"matching"``, ``"minimum-phase"``,
        ``"detectability"``).
    """

    def __init__(self, condition: str, message: str):
        super().__init__(message)
        self.condition = condition


class LMIError(SmofdiError, RuntimeError):
    """The LMI synthesis is infeasible or the solver did not reach an optimal status."""
