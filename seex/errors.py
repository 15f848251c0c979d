"""The exception types that user-facing commands turn into one line.

Raise :class:`SeexError` (or a subclass) for anything the user can fix: a bad option, a missing
file, an incompatible snapshot. Its message must name the problem *and* the fix. Library
sub-packages may define their own subclasses (``seex.envs`` does). :class:`Stopped` is no error:
a run that stopped on a signal after writing its checkpoint.
"""


class SeexError(Exception):
    """A problem with the user's input; the message names the problem and the fix."""


class Stopped(BaseException):
    """A run stopped on a signal (SIGTERM, SIGINT) after writing a checkpoint.

    Like ``KeyboardInterrupt`` it is no ``Exception``: nothing on the way out takes it for a
    failure (the run directory is marked stopped, not failed; a Hydra sweep ends with it instead
    of going on to its next job). ``status`` is the exit status, 128 + the signal's number.
    """

    def __init__(self, message: str, status: int):
        super().__init__(message)
        self.status = status

    def __reduce__(self):
        """Pickled with its status: a joblib sweep's worker sends it to its parent, and an
        exception that cannot be rebuilt there breaks the whole pool."""
        return type(self), (str(self), self.status)
