"""Readers of published robot datasets (MRCLAM, CARMEN)."""
