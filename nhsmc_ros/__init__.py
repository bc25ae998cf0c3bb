"""nhsmc_ros: robust sliding-mode trajectory tracking for nonholonomic mechanical systems."""

__version__ = "0.1.0"
