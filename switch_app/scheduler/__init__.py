"""Switch scheduler layer."""
