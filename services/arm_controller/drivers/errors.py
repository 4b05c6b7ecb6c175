"""Exceptions raised at the arm driver boundary."""


class ArmDriverError(Exception):
    """Base class for every error an arm driver raises."""


class CommandRejectedError(ArmDriverError, ValueError):
    """A command's values were refused before anything was sent to the arm."""


class NonFiniteCommandError(CommandRejectedError):
    """A command contained NaN or infinity."""


class JointLimitError(CommandRejectedError):
    """A command lies outside the configured joint or gripper limits."""


class ArmStateError(ArmDriverError):
    """The arm's mode, role or enable state does not allow this request."""


class ArmNotConnectedError(ArmDriverError):
    """The driver was used before `connect()` or after `disconnect()`."""


class ArmConnectionError(ArmDriverError):
    """Opening the transport failed, the arm did not answer, or a send failed."""


class BackendUnavailableError(ArmDriverError, ImportError):
    """The backend is unknown or its optional dependencies are not installed."""
