"""sim_plants: simulated plants of ilc-ros (pure Python models) and thin rclpy plant nodes.

Each plant lives in its own sub-package with its model code and one parameter data file;
``sim_plants.registry`` maps plant names (as used by ``./ilc experiment PLANT`` and the
learner's ``model`` parameter) to their setups.
"""
