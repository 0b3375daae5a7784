"""Switch cli layer."""
