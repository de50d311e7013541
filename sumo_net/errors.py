"""The one error class of the SUMO side."""


class NetworkError(ValueError):
    """A problem with a network, a network spec or the simulation it runs: the message names
    the file and the problem in one line. A `ValueError`, so that a gymnasium user who
    catches bad arguments with `except ValueError` catches these too."""
