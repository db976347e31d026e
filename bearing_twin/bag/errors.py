"""The one error type of the bag tooling."""


class BagError(ValueError):
    """
    A bag cannot be used: the message is one line that names the problem.

    It derives from ValueError so that ``bearing-twin`` prints it as a one-line error with
    exit code 2, without a traceback.
    """
