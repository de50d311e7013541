"""The one error class of the SUMO side."""


class NetworkError(Exception):
    """A problem with a network, a network spec or the simulation it runs: the message names
    the file and the problem in one line."""
