"""ilc_nodes: the ROS 2 nodes of ilc-ros and the `ilc` command line."""
