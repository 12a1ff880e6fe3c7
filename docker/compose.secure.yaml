# The signed and SROS2-secured swarm on a full ROS 2 install: one container per node, each with
# only its own keys and its own enclave, real time. Cannot be run on the PyPI-wheel build of this
# repository (no DDS Security there) and was not run where it was written (no Docker daemon).
#
#   docker compose -f docker/compose.secure.yaml build
#   docker compose -f docker/compose.secure.yaml run --rm keys        # once: writes docker/keys
#   ROS_DOMAIN_ID=42 docker compose -f docker/compose.secure.yaml up   # fly
#   docker compose -f docker/compose.secure.yaml run --rm operator formation obstacle add --keys /keys --circle 600 0 12
#
# The one-shot "keys" service (profile keys) runs `formation keys create /keys --scenario ... --sros2`
# into docker/keys on the host: the swarm's Ed25519 roster and private keys (signed messages,
# formation_ros.auth) and the SROS2 keystore docker/keys/sros2 (CA, one enclave per node, signed
# governance and permissions). Every swarm container then mounts, read-only, the public roster,
# its own node's private key and its own enclave only, and runs with ROS_SECURITY_ENABLE=true,
# ROS_SECURITY_STRATEGY=Enforce and `--ros-args --enclave /<node>`: exactly what
# `formation launch --sros2 docker/keys/sros2` starts (formation_bringup.security.Sros2Run;
# tests/docker checks they agree). The "operator" service (profile operator) holds the operator
# key, the only one the swarm's services accept a signed add / remove obstacle or set maneuver
# from; the "record" profile adds a verifying recorder.
name: formation-secure

x-formation: &formation
  image: formation-swarm:jazzy
  build:
    context: ..
    dockerfile: docker/Dockerfile
  init: true
  networks: [formation]
  environment: &environment
    ROS_DOMAIN_ID: ${ROS_DOMAIN_ID:-42}
    ROS_AUTOMATIC_DISCOVERY_RANGE: SUBNET
    FASTDDS_BUILTIN_TRANSPORTS: UDPv4
    RMW_IMPLEMENTATION: rmw_fastrtps_cpp
    PYTHONUNBUFFERED: "1"
    ROS_SECURITY_KEYSTORE: /keys/sros2
    ROS_SECURITY_ENABLE: "true"
    ROS_SECURITY_STRATEGY: Enforce
    FORMATION_ROSTER: /keys/roster.yaml
    FORMATION_INSECURE: "0"

services:
  # once, before the swarm: docker compose -f docker/compose.secure.yaml run --rm keys
  keys:
    <<: *formation
    profiles: [keys]
    volumes: ["./keys:/keys"]
    command: ["formation", "keys", "create", "/keys", "--scenario", "/formation/${SCENARIO:-scenarios/contrast.yaml}", "--sros2"]
  planner:
    <<: *formation
    environment:
      <<: *environment
      FORMATION_KEYS: /keys/private/affine_planner.pem
    volumes:
      - "./keys/roster.yaml:/keys/roster.yaml:ro"
      - "./keys/private/affine_planner.pem:/keys/private/affine_planner.pem:ro"
      - "./keys/sros2/enclaves/affine_planner:/keys/sros2/enclaves/affine_planner:ro"
    command: ["python", "-m", "affine_planner_node.node", "--ros-args", "--enclave", "/affine_planner", "-p", "scenario:=/formation/${SCENARIO:-scenarios/contrast.yaml}", "-p", "use_sim_time:=false", "-p", "method:=${METHOD:-proposed}", "-p", "mode:=realtime"]
  virtual_leader:
    <<: *formation
    environment:
      <<: *environment
      FORMATION_KEYS: /keys/private/virtual_leader.pem
    volumes:
      - "./keys/roster.yaml:/keys/roster.yaml:ro"
      - "./keys/private/virtual_leader.pem:/keys/private/virtual_leader.pem:ro"
      - "./keys/sros2/enclaves/virtual_leader:/keys/sros2/enclaves/virtual_leader:ro"
    command: ["python", "-m", "virtual_leader_node.node", "--ros-args", "--enclave", "/virtual_leader", "-p", "scenario:=/formation/${SCENARIO:-scenarios/contrast.yaml}", "-p", "use_sim_time:=false", "-p", "method:=${METHOD:-proposed}", "-p", "mode:=realtime", "-p", "max_rate:=0.0", "-p", "wait_for_subscribers:=8"]
  obstacles:
    <<: *formation
    environment:
      <<: *environment
      FORMATION_KEYS: /keys/private/obstacle_server.pem
    volumes:
      - "./keys/roster.yaml:/keys/roster.yaml:ro"
      - "./keys/private/obstacle_server.pem:/keys/private/obstacle_server.pem:ro"
      - "./keys/sros2/enclaves/obstacle_server:/keys/sros2/enclaves/obstacle_server:ro"
    command: ["python", "-m", "obstacle_server.node", "--ros-args", "--enclave", "/obstacle_server", "-p", "scenario:=/formation/${SCENARIO:-scenarios/contrast.yaml}", "-p", "use_sim_time:=false"]
  uav1:
    <<: *formation
    environment:
      <<: *environment
      FORMATION_KEYS: /keys/private/uav1.pem
    volumes:
      - "./keys/roster.yaml:/keys/roster.yaml:ro"
      - "./keys/private/uav1.pem:/keys/private/uav1.pem:ro"
      - "./keys/sros2/enclaves/uav1/agent:/keys/sros2/enclaves/uav1/agent:ro"
    command: ["python", "-m", "agent_node.node", "--ros-args", "--enclave", "/uav1/agent", "-r", "__ns:=/uav1", "-p", "scenario:=/formation/${SCENARIO:-scenarios/contrast.yaml}", "-p", "use_sim_time:=false", "-p", "method:=${METHOD:-proposed}", "-p", "mode:=realtime", "-p", "agent_id:=1", "-p", "plant:=ideal"]
  uav2:
    <<: *formation
    environment:
      <<: *environment
      FORMATION_KEYS: /keys/private/uav2.pem
    volumes:
      - "./keys/roster.yaml:/keys/roster.yaml:ro"
      - "./keys/private/uav2.pem:/keys/private/uav2.pem:ro"
      - "./keys/sros2/enclaves/uav2/agent:/keys/sros2/enclaves/uav2/agent:ro"
    command: ["python", "-m", "agent_node.node", "--ros-args", "--enclave", "/uav2/agent", "-r", "__ns:=/uav2", "-p", "scenario:=/formation/${SCENARIO:-scenarios/contrast.yaml}", "-p", "use_sim_time:=false", "-p", "method:=${METHOD:-proposed}", "-p", "mode:=realtime", "-p", "agent_id:=2", "-p", "plant:=ideal"]
  uav3:
    <<: *formation
    environment:
      <<: *environment
      FORMATION_KEYS: /keys/private/uav3.pem
    volumes:
      - "./keys/roster.yaml:/keys/roster.yaml:ro"
      - "./keys/private/uav3.pem:/keys/private/uav3.pem:ro"
      - "./keys/sros2/enclaves/uav3/agent:/keys/sros2/enclaves/uav3/agent:ro"
    command: ["python", "-m", "agent_node.node", "--ros-args", "--enclave", "/uav3/agent", "-r", "__ns:=/uav3", "-p", "scenario:=/formation/${SCENARIO:-scenarios/contrast.yaml}", "-p", "use_sim_time:=false", "-p", "method:=${METHOD:-proposed}", "-p", "mode:=realtime", "-p", "agent_id:=3", "-p", "plant:=ideal"]
  uav4:
    <<: *formation
    environment:
      <<: *environment
      FORMATION_KEYS: /keys/private/uav4.pem
    volumes:
      - "./keys/roster.yaml:/keys/roster.yaml:ro"
      - "./keys/private/uav4.pem:/keys/private/uav4.pem:ro"
      - "./keys/sros2/enclaves/uav4/agent:/keys/sros2/enclaves/uav4/agent:ro"
    command: ["python", "-m", "agent_node.node", "--ros-args", "--enclave", "/uav4/agent", "-r", "__ns:=/uav4", "-p", "scenario:=/formation/${SCENARIO:-scenarios/contrast.yaml}", "-p", "use_sim_time:=false", "-p", "method:=${METHOD:-proposed}", "-p", "mode:=realtime", "-p", "agent_id:=4", "-p", "plant:=ideal"]
  uav5:
    <<: *formation
    environment:
      <<: *environment
      FORMATION_KEYS: /keys/private/uav5.pem
    volumes:
      - "./keys/roster.yaml:/keys/roster.yaml:ro"
      - "./keys/private/uav5.pem:/keys/private/uav5.pem:ro"
      - "./keys/sros2/enclaves/uav5/agent:/keys/sros2/enclaves/uav5/agent:ro"
    command: ["python", "-m", "agent_node.node", "--ros-args", "--enclave", "/uav5/agent", "-r", "__ns:=/uav5", "-p", "scenario:=/formation/${SCENARIO:-scenarios/contrast.yaml}", "-p", "use_sim_time:=false", "-p", "method:=${METHOD:-proposed}", "-p", "mode:=realtime", "-p", "agent_id:=5", "-p", "plant:=ideal"]
  uav6:
    <<: *formation
    environment:
      <<: *environment
      FORMATION_KEYS: /keys/private/uav6.pem
    volumes:
      - "./keys/roster.yaml:/keys/roster.yaml:ro"
      - "./keys/private/uav6.pem:/keys/private/uav6.pem:ro"
      - "./keys/sros2/enclaves/uav6/agent:/keys/sros2/enclaves/uav6/agent:ro"
    command: ["python", "-m", "agent_node.node", "--ros-args", "--enclave", "/uav6/agent", "-r", "__ns:=/uav6", "-p", "scenario:=/formation/${SCENARIO:-scenarios/contrast.yaml}", "-p", "use_sim_time:=false", "-p", "method:=${METHOD:-proposed}", "-p", "mode:=realtime", "-p", "agent_id:=6", "-p", "plant:=ideal"]
  uav7:
    <<: *formation
    environment:
      <<: *environment
      FORMATION_KEYS: /keys/private/uav7.pem
    volumes:
      - "./keys/roster.yaml:/keys/roster.yaml:ro"
      - "./keys/private/uav7.pem:/keys/private/uav7.pem:ro"
      - "./keys/sros2/enclaves/uav7/agent:/keys/sros2/enclaves/uav7/agent:ro"
    command: ["python", "-m", "agent_node.node", "--ros-args", "--enclave", "/uav7/agent", "-r", "__ns:=/uav7", "-p", "scenario:=/formation/${SCENARIO:-scenarios/contrast.yaml}", "-p", "use_sim_time:=false", "-p", "method:=${METHOD:-proposed}", "-p", "mode:=realtime", "-p", "agent_id:=7", "-p", "plant:=ideal"]
  # docker compose -f docker/compose.secure.yaml --profile record up: record, verified (forged
  # samples are refused by the recorder too), into docker/bags/${BAG:-flight}
  recorder:
    <<: *formation
    profiles: [record]
    environment:
      <<: *environment
      ROS_SECURITY_ENCLAVE_OVERRIDE: /formation_recorder
    volumes:
      - "./bags:/bags"
      - "./keys/roster.yaml:/keys/roster.yaml:ro"
      - "./keys/sros2/enclaves/formation_recorder:/keys/sros2/enclaves/formation_recorder:ro"
    stop_grace_period: 20s
    command: ["formation", "record", "-o", "/bags/${BAG:-flight}", "--meta", "mode=realtime", "--meta", "duration=${DURATION:-40}"]
  # docker compose -f docker/compose.secure.yaml run --rm operator formation obstacle ... --keys /keys
  operator:
    <<: *formation
    profiles: [operator]
    environment:
      <<: *environment
      ROS_SECURITY_ENCLAVE_OVERRIDE: /formation_operator
    volumes:
      - "./keys/roster.yaml:/keys/roster.yaml:ro"
      - "./keys/private/operator.pem:/keys/private/operator.pem:ro"
      - "./keys/sros2/enclaves/formation_operator:/keys/sros2/enclaves/formation_operator:ro"
    command: ["formation", "obstacle", "list", "--keys", "/keys"]

networks:
  formation:
    driver: bridge
