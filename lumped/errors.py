"""Error types shared by the whole project.

Every user mistake (bad data file, bad argument, a simulation that blows up) raises one of these with a
message that names the cause, so the command line can print one line instead of a traceback.
"""


class SuspoptError(Exception):
    """Base class of the errors suspopt raises for bad input or failed runs."""


class DataFileError(SuspoptError, ValueError):
    """A data file (vehicle description, curve, case, manoeuvre) is malformed; the message names the file
    and the key."""


class FitError(SuspoptError, ValueError):
    """A characteristic could not be fitted to its curve data within the allowed residual."""


class SimulationError(SuspoptError, RuntimeError):
    """A simulation diverged or produced non-finite values; the message gives the time it happened."""
