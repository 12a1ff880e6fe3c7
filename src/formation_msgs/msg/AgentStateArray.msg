# The states of several UAVs in one message: what one agent host (agent_node.host, formation
# launch --agents-per-process K) published on its agents' /uav<i>/state topics during one tick
# of its shared real-time timer. Published on /formation/agent_states, real time only; the
# per-agent /uav<i>/state topics carry the same samples. Swarm-wide consumers (planner, virtual
# leader, obstacle server, the launcher's monitor, the other hosts) read one of these per host
# and tick instead of one message per agent (parameter aggregate_states).

std_msgs/Header header       # stamp: the latest sample time among states; frame_id: world frame
AgentState[] states          # each exactly as published on /uav<agent_id>/state, ascending agent_id
