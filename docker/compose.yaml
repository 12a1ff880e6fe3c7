# The formation swarm as containers: one per node, each its own DDS participant, real time.
#
#   docker compose -f docker/compose.yaml build
#   ROS_DOMAIN_ID=42 docker compose -f docker/compose.yaml up               # fly
#   ROS_DOMAIN_ID=42 docker compose -f docker/compose.yaml --profile record up   # fly and record
#
# Services: planner, virtual_leader, obstacles and uav1..uav7 (the 7 agents of the default
# scenario, scenarios/contrast.yaml), on the user-defined bridge network "formation", all in the
# ROS domain ${ROS_DOMAIN_ID} (default 42). The commands are those `formation launch --mode
# realtime` runs (formation_bringup.commands.launch.node_specs; tests/docker checks they agree).
# SCENARIO (a path inside the repository, default scenarios/contrast.yaml) and METHOD (proposed
# or affine) choose the flight; a scenario with another number of agents needs as many uav
# services. The "record" profile adds a recorder writing docker/bags/${BAG:-flight}.
name: formation

x-formation: &formation
  image: formation-swarm:jazzy
  build:
    context: ..
    dockerfile: docker/Dockerfile
  init: true
  networks: [formation]
  environment:
    ROS_DOMAIN_ID: ${ROS_DOMAIN_ID:-42}
    ROS_AUTOMATIC_DISCOVERY_RANGE: SUBNET
    FASTDDS_BUILTIN_TRANSPORTS: UDPv4
    RMW_IMPLEMENTATION: rmw_fastrtps_cpp
    PYTHONUNBUFFERED: "1"

services:
  planner:
    <<: *formation
    command: ["python", "-m", "affine_planner_node.node", "--ros-args", "-p", "scenario:=/formation/${SCENARIO:-scenarios/contrast.yaml}", "-p", "use_sim_time:=false", "-p", "method:=${METHOD:-proposed}", "-p", "mode:=realtime"]
  virtual_leader:
    <<: *formation
    command: ["python", "-m", "virtual_leader_node.node", "--ros-args", "-p", "scenario:=/formation/${SCENARIO:-scenarios/contrast.yaml}", "-p", "use_sim_time:=false", "-p", "method:=${METHOD:-proposed}", "-p", "mode:=realtime", "-p", "max_rate:=0.0", "-p", "wait_for_subscribers:=8"]
  obstacles:
    <<: *formation
    command: ["python", "-m", "obstacle_server.node", "--ros-args", "-p", "scenario:=/formation/${SCENARIO:-scenarios/contrast.yaml}", "-p", "use_sim_time:=false"]
  uav1:
    <<: *formation
    command: ["python", "-m", "agent_node.node", "--ros-args", "-r", "__ns:=/uav1", "-p", "scenario:=/formation/${SCENARIO:-scenarios/contrast.yaml}", "-p", "use_sim_time:=false", "-p", "method:=${METHOD:-proposed}", "-p", "mode:=realtime", "-p", "agent_id:=1", "-p", "plant:=ideal"]
  uav2:
    <<: *formation
    command: ["python", "-m", "agent_node.node", "--ros-args", "-r", "__ns:=/uav2", "-p", "scenario:=/formation/${SCENARIO:-scenarios/contrast.yaml}", "-p", "use_sim_time:=false", "-p", "method:=${METHOD:-proposed}", "-p", "mode:=realtime", "-p", "agent_id:=2", "-p", "plant:=ideal"]
  uav3:
    <<: *formation
    command: ["python", "-m", "agent_node.node", "--ros-args", "-r", "__ns:=/uav3", "-p", "scenario:=/formation/${SCENARIO:-scenarios/contrast.yaml}", "-p", "use_sim_time:=false", "-p", "method:=${METHOD:-proposed}", "-p", "mode:=realtime", "-p", "agent_id:=3", "-p", "plant:=ideal"]
  uav4:
    <<: *formation
    command: ["python", "-m", "agent_node.node", "--ros-args", "-r", "__ns:=/uav4", "-p", "scenario:=/formation/${SCENARIO:-scenarios/contrast.yaml}", "-p", "use_sim_time:=false", "-p", "method:=${METHOD:-proposed}", "-p", "mode:=realtime", "-p", "agent_id:=4", "-p", "plant:=ideal"]
  uav5:
    <<: *formation
    command: ["python", "-m", "agent_node.node", "--ros-args", "-r", "__ns:=/uav5", "-p", "scenario:=/formation/${SCENARIO:-scenarios/contrast.yaml}", "-p", "use_sim_time:=false", "-p", "method:=${METHOD:-proposed}", "-p", "mode:=realtime", "-p", "agent_id:=5", "-p", "plant:=ideal"]
  uav6:
    <<: *formation
    command: ["python", "-m", "agent_node.node", "--ros-args", "-r", "__ns:=/uav6", "-p", "scenario:=/formation/${SCENARIO:-scenarios/contrast.yaml}", "-p", "use_sim_time:=false", "-p", "method:=${METHOD:-proposed}", "-p", "mode:=realtime", "-p", "agent_id:=6", "-p", "plant:=ideal"]
  uav7:
    <<: *formation
    command: ["python", "-m", "agent_node.node", "--ros-args", "-r", "__ns:=/uav7", "-p", "scenario:=/formation/${SCENARIO:-scenarios/contrast.yaml}", "-p", "use_sim_time:=false", "-p", "method:=${METHOD:-proposed}", "-p", "mode:=realtime", "-p", "agent_id:=7", "-p", "plant:=ideal"]
  # docker compose --profile record up: also record every formation topic (MCAP) into
  # docker/bags/${BAG:-flight}; Ctrl-C / `docker compose stop` closes the bag cleanly (SIGTERM).
  recorder:
    <<: *formation
    profiles: [record]
    volumes: ["./bags:/bags"]
    stop_grace_period: 20s
    command: ["formation", "record", "-o", "/bags/${BAG:-flight}", "--meta", "mode=realtime", "--meta", "duration=${DURATION:-40}"]

networks:
  formation:
    driver: bridge
