"""Errors that the command line reports as one clear line with exit code 2."""


class GiBenchError(Exception):
    """A user-facing error: the message names the problem and the fix."""


class UsageError(GiBenchError):
    """Bad arguments or bad input data."""
