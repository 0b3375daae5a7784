"""Switch sim layer."""
