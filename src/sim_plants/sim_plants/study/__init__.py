"""Monte Carlo studies on plants: the per-task function (``run``) and the distributed engine (``engine``).

The spec, task list and statistics are ROS- and plant-free, in ilc_core.study.
"""
