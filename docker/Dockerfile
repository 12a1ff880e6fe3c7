# The formation stack on a full ROS 2 Jazzy install (Ubuntu 24.04, system Python 3.12).
#
#   docker compose -f docker/compose.yaml build        # from the repository root
#   docker build -f docker/Dockerfile -t formation-swarm:jazzy .
#
# ros2_ws/setup.sh sees the sourced /opt/ros/jazzy and then uses the system rclpy, message
# packages and colcon; it creates ros2_ws/venv with --system-site-packages and installs only the
# non-ROS requirements (everything below the "ros-wheels end" marker of ros2_ws/requirements.txt),
# then colcon-builds src/. See docker/README.md.
FROM ros:jazzy-ros-base

SHELL ["/bin/bash", "-o", "pipefail", "-c"]
ENV DEBIAN_FRONTEND=noninteractive \
    PYTHONUNBUFFERED=1 \
    PIP_NO_CACHE_DIR=1

# setup.sh's prerequisites: venv/ensurepip, Python headers (formation_msgs is compiled), C/C++
# compilers, make, cmake. The Fast DDS RMW and the MCAP storage plugin let `ros2 bag` read and
# record the same bags as `formation record`.
RUN apt-get update \
    && apt-get install -y --no-install-recommends \
        python3-venv python3-pip python3-dev build-essential cmake \
        ros-jazzy-rmw-fastrtps-cpp ros-jazzy-rosbag2-storage-mcap \
    && rm -rf /var/lib/apt/lists/*

WORKDIR /formation
COPY . /formation

# The same one-command setup as on a workstation, against the system ROS.
RUN source /opt/ros/jazzy/setup.bash \
    && bash ros2_ws/setup.sh

# Fail the build, not the flight, if the environment is broken (e.g. a NumPy the system message
# packages cannot work with): import and round-trip the messages the stack exchanges.
RUN source ros2_ws/activate.sh \
    && formation info \
    && python -c "from rclpy.serialization import serialize_message as s, deserialize_message as d; \
from formation_msgs.msg import AccelCommand, AgentState, AffineTransform, NominalFormation; \
from geometry_msgs.msg import Vector3Stamped; from visualization_msgs.msg import MarkerArray; \
from rosgraph_msgs.msg import Clock; \
m = AffineTransform(a=[1.0, 0.0, 0.0, 1.0], b=[2.0, 3.0]); assert list(d(s(m), AffineTransform).b) == [2.0, 3.0]; \
[d(s(c()), c) for c in (AccelCommand, AgentState, NominalFormation, Vector3Stamped, MarkerArray, Clock)]; print('messages ok')"

# Containers of one swarm find each other over the compose network (multicast on its subnet);
# UDP only: no shared-memory transport between containers.
ENV ROS_AUTOMATIC_DISCOVERY_RANGE=SUBNET \
    FASTDDS_BUILTIN_TRANSPORTS=UDPv4 \
    RMW_IMPLEMENTATION=rmw_fastrtps_cpp

ENTRYPOINT ["bash", "/formation/docker/entrypoint.sh"]
CMD ["formation", "info"]
