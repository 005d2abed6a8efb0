# ROS 2 parameter file of the ejet demo graph, written from ilc_nodes.graph_spec by
# `python -m ilc_nodes.graph_spec --write-config DIR` (do not edit: a test keeps it equal).
# Use: ros2 launch ilc_nodes plant_learner_logger.launch.py plant:=ejet
/ejet/ejet:
  ros__parameters:
    feedforward_timeout: 10.0
    n_trials: 10
    seed: 0
    wait_for_subscribers: 2
/ejet/learner:
  ros__parameters:
    law: newton
    law_options: '{}'
    model: ejet
    state_file: ilc_log/learner_ejet.npz
/trial_logger:
  ros__parameters:
    output: ilc_log/bag
