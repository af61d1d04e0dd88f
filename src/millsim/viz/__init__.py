"""Figures from results (they read results files, never the running state)."""
