"""The package's version (its own module, so that what records it imports no more)."""

__version__ = "0.1.0"
