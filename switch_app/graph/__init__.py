"""Switch graph layer."""
