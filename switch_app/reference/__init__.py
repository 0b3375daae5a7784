"""Switch reference layer."""
