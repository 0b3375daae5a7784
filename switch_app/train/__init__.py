"""Switch train layer."""
