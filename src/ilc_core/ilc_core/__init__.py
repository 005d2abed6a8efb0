"""ilc_core: the pure-Python maths of ilc-ros.

Nothing in this package imports rclpy; the ROS nodes and the offline CLI both call it, so
they compute the same numbers. Sub-packages, one concept each, are added by the issues
that need them (lifted models, laws, stable inversion, Q-filters, pulse design).
"""
