"""rclpy nodes: thin wrappers around nhsmc_ros.core."""
