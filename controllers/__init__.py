"""Controllers built from the shared model (SDRE, NMPC, two-stage, baselines)."""
