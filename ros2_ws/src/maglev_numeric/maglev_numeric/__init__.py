"""The numeric path: the graph's control loop with the controllers in process (no DDS, no rclpy)."""
