# ROS 2 parameter file of the murd demo graph, written from ilc_nodes.graph_spec by
# `python -m ilc_nodes.graph_spec --write-config DIR` (do not edit: a test keeps it equal).
# Use: ros2 launch ilc_nodes plant_learner_logger.launch.py plant:=murd
/murd/x/learner:
  ros__parameters:
    law: adaptive-q
    law_options: '{}'
    model: murd-x
    state_file: ilc_log/learner_murd_x.npz
/murd/x/murd:
  ros__parameters:
    axis: x
    feedforward_timeout: 10.0
    n_trials: 10
    seed: 0
    wait_for_subscribers: 2
/murd/y/learner:
  ros__parameters:
    law: adaptive-q
    law_options: '{}'
    model: murd-y
    state_file: ilc_log/learner_murd_y.npz
/murd/y/murd:
  ros__parameters:
    axis: y
    feedforward_timeout: 10.0
    n_trials: 10
    seed: 0
    wait_for_subscribers: 2
/murd/z/learner:
  ros__parameters:
    law: adaptive-q
    law_options: '{}'
    model: murd-z
    state_file: ilc_log/learner_murd_z.npz
/murd/z/murd:
  ros__parameters:
    axis: z
    feedforward_timeout: 10.0
    n_trials: 10
    seed: 0
    wait_for_subscribers: 2
/trial_logger:
  ros__parameters:
    output: ilc_log/bag
