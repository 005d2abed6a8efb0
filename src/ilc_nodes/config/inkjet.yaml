# ROS 2 parameter file of the inkjet demo graph, written from ilc_nodes.graph_spec by
# `python -m ilc_nodes.graph_spec --write-config DIR` (do not edit: a test keeps it equal).
# Use: ros2 launch ilc_nodes plant_learner_logger.launch.py plant:=inkjet
/inkjet/inkjet_channel:
  ros__parameters:
    feedforward_timeout: 10.0
    n_trials: 10
    pulse_method: fir
    seed: 0
    wait_for_subscribers: 2
/inkjet/learner:
  ros__parameters:
    law: norm-optimal
    law_options: '{}'
    model: inkjet
    state_file: ilc_log/learner_inkjet.npz
/trial_logger:
  ros__parameters:
    output: ilc_log/bag
