# ROS 2 parameter file of the printhead demo graph, written from ilc_nodes.graph_spec by
# `python -m ilc_nodes.graph_spec --write-config DIR` (do not edit: a test keeps it equal).
# Use: ros2 launch ilc_nodes plant_learner_logger.launch.py plant:=printhead
/printhead/learner:
  ros__parameters:
    law: ililc
    law_options: '{}'
    model: printhead
    state_file: ilc_log/learner_printhead.npz
/printhead/printhead:
  ros__parameters:
    feedforward_timeout: 10.0
    n_trials: 10
    seed: 0
    wait_for_subscribers: 2
/trial_logger:
  ros__parameters:
    output: ilc_log/bag
