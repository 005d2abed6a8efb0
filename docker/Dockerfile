# ilc-ros on the official ROS 2 Jazzy image (the project's default distribution). Build from the
# repository root:  docker build -f docker/Dockerfile -t ilc-ros .
# The nodes run in the project venv (CPython 3.11, the pinned PyPI ROS 2 wheels, numpy 2); the apt ROS 2
# of the base image supplies only the `ros2` command line, in its own processes (docker/README.md says why).
FROM ros:jazzy

SHELL ["/bin/bash", "-c"]
ENV ROS_DISTRO=jazzy \
    ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST \
    RMW_IMPLEMENTATION=rmw_fastrtps_cpp \
    PYTHON=python3.11

WORKDIR /ilc_ros
COPY Makefile ilc ruff.toml ./
COPY tools/ tools/
COPY requirements/ requirements/
COPY src/ src/
COPY examples/ examples/
COPY docker/ docker/
RUN mkdir -p ros2_ws && ln -s ../src ros2_ws/src && ILC_APT=1 docker/install.sh && rm -rf /root/.cache/pip

ENTRYPOINT ["/ilc_ros/docker/entrypoint.sh"]
CMD ["bash"]
