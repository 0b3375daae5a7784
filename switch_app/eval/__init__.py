"""Switch eval layer."""
