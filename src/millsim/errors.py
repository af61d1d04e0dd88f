"""Exceptions that reach the user as one clear message."""


class MillsimError(Exception):
    """Base class of every error millsim reports to the user."""


class ScenarioError(MillsimError, ValueError):
    """A scenario key has a value that is not allowed.

    The message names the key (as a dotted path such as ``materials[1].density``),
    the value found and what is allowed.
    """

    def __init__(self, key: str, value: object, allowed: str):
        self.key = key
        self.value = value
        self.allowed = allowed
        shown = repr(value)
        if len(shown) > 160:  # long lists (polygons) are cut in the message, kept in .value
            shown = shown[:150] + " …" + shown[-8:]
        super().__init__(f"{key} = {shown}: {allowed}")


class SimulationError(MillsimError, RuntimeError):
    """A run went wrong (NaN, escaped particle, unresolved contact)."""


class ResultsError(MillsimError):
    """A run folder or its files cannot be read (missing, damaged, locked, foreign)."""
