"""The engine's data: the particle store and what changes it (``store``)."""
