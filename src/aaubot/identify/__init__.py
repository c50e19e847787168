"""Parameter identification (seed App. A.1)."""
