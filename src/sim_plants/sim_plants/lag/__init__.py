"""A first-order discrete lag: the small teaching plant used by the quick demo and the
ROS integration tests (fast, exactly known). Not from any source document."""
