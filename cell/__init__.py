"""harnesscell's cell: running recipes on a real or simulated wire-harness cell."""

__version__ = "0.1.0"
