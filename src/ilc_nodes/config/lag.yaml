# ROS 2 parameter file of the lag demo graph, written from ilc_nodes.graph_spec by
# `python -m ilc_nodes.graph_spec --write-config DIR` (do not edit: a test keeps it equal).
# Use: ros2 launch ilc_nodes plant_learner_logger.launch.py plant:=lag
/lag/learner:
  ros__parameters:
    law: ptype
    law_options: '{}'
    model: lag
    state_file: ilc_log/learner_lag.npz
/lag/plant:
  ros__parameters:
    feedforward_timeout: 10.0
    n_trials: 10
    plant: lag
    seed: 0
    wait_for_subscribers: 2
/trial_logger:
  ros__parameters:
    output: ilc_log/bag
