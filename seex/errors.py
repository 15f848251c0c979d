"""The one exception type that user-facing commands turn into a one-line error.

Raise :class:`SeexError` (or a subclass) for anything the user can fix: a bad option, a missing
file, an incompatible snapshot. Its message must name the problem *and* the fix. Library
sub-packages may define their own subclasses (``seex.envs`` does).
"""


class SeexError(Exception):
    """A problem with the user's input; the message names the problem and the fix."""
