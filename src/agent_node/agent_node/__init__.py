"""One UAV of the formation as an rclpy node (thin shell around formation_core.agent)."""
