"""Switch policy layer."""
