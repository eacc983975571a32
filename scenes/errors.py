"""The project's one exception base class.

Every error Groovebench raises on purpose (a bad scene file, a packing limit, a CSG failure, a
missing baseline, ...) derives from ``GroovebenchError``, so a command line can tell the
project's own, explained errors (exit status 2: bad input) from a defect (exit status 3). It
lives at the bottom layer, beside the scene model, so every other layer can import it.
"""


class GroovebenchError(Exception):
    """Base of every error Groovebench raises on purpose; its message is for the user."""
