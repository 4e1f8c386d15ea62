"""H-infinity synthesis engine (LMI and Riccati), independent norm, certificates."""
