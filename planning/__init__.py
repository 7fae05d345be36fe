"""Global planning (A*, exploratory A*, frontier baseline) and local control (DWA, NMPC)."""
