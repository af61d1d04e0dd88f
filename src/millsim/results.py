"""The results reader's public name: ``millsim.results.load(run_dir)`` (the reader
itself is ``millsim.io.results``, beside the writer of the files it reads)."""

from millsim.io.results import Frame, Frames, Results, load

__all__ = ["Frame", "Frames", "Results", "load"]
