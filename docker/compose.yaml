# The printhead graph, one container per node (docker compose -f docker/compose.yaml up, from the
# repository root, after `docker build -f docker/Dockerfile -t ilc-ros .`).
# network_mode host: DDS discovery between the containers; ipc host: Fast DDS's shared-memory transport
# (without a shared IPC namespace the containers discover each other but receive no data).
x-node: &node
  image: ilc-ros
  network_mode: host
  ipc: host
  environment:
    ROS_DOMAIN_ID: "${ROS_DOMAIN_ID:-0}"
    ROS_AUTOMATIC_DISCOVERY_RANGE: LOCALHOST

services:
  plant:
    <<: *node
    command: ros2 run sim_plants printhead --ros-args -r __ns:=/printhead -p n_trials:=10
  learner:
    <<: *node
    command: ros2 run ilc_nodes learner --ros-args -r __ns:=/printhead -p model:=printhead -p law:=ililc
  pulse_server:
    <<: *node
    command: ros2 run ilc_nodes pulse_server
  trial_logger:
    <<: *node
    # the bag outlives the container: ./logs/printhead on the host
    volumes:
      - ../logs:/ilc_ros/logs
    command: ros2 run ilc_nodes trial_logger --ros-args -p output:=/ilc_ros/logs/printhead
