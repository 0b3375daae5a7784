"""Switch motion layer."""
