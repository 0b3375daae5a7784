"""Switch app layer."""
