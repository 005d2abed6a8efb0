# ilc-ros on a full ROS 2 Jazzy install (official image), so that `ros2 run`, `ros2 service
# call`, `ros2 bag info/play` work. Build from the repository root:
#   docker build -f docker/Dockerfile -t ilc-ros .
FROM ros:jazzy

SHELL ["/bin/bash", "-c"]
ENV ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST

# ROS pieces the PyPI set provides locally (rmw, std_srvs, rosbag2 with the MCAP plugin),
# plus the numerics from Debian/Ubuntu where packaged.
RUN apt-get update && apt-get install -y --no-install-recommends \
      python3-pip python3-colcon-common-extensions \
      python3-numpy python3-scipy python3-yaml python3-matplotlib python3-pytest \
      ros-jazzy-rmw-fastrtps-cpp ros-jazzy-std-srvs ros-jazzy-rosbag2 ros-jazzy-rosbag2-storage-mcap \
    && rm -rf /var/lib/apt/lists/*

# Python packages Ubuntu does not ship at the versions used here (versions as in requirements/common.txt).
COPY requirements/common.txt /tmp/requirements.txt
RUN pip3 install --break-system-packages --no-cache-dir \
      $(grep -E '^(casadi|cvxpy|clarabel|scs|mcap|mcap-ros2-support|rosbags)==' /tmp/requirements.txt)

WORKDIR /ilc_ros
COPY src/ src/
RUN mkdir -p ros2_ws && ln -s ../src ros2_ws/src \
    && source /opt/ros/jazzy/setup.bash \
    && cd ros2_ws && colcon build --cmake-args -DBUILD_TESTING=OFF

ENV RMW_IMPLEMENTATION=rmw_fastrtps_cpp
RUN printf 'source /opt/ros/jazzy/setup.bash\nsource /ilc_ros/ros2_ws/install/setup.bash\nexec "$@"\n' > /entrypoint.sh
ENTRYPOINT ["bash", "/entrypoint.sh"]
CMD ["bash"]
