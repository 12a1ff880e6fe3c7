# Controls that realise a commanded virtual acceleration by feedback linearisation (eqs. 1-4,
# with the sign errors of the printed eq. 4 corrected, see docs/algorithm.md).
# Published by mavlink_bridge on /uav<i>/attitude_setpoint.

std_msgs/Header header       # stamp: time of the command; frame_id: world frame
uint32 agent_id              # 1-based id
float64 bank_angle           # roll sent to the autopilot [rad], positive right wing down (= -phi of eq. 2, whose
                             # phi > 0 turns left in this frame: chi grows from +x towards +y)
float64 load_factor          # n = L / (m g) [-]
float64 pitch                # pitch angle realising n through the lift model [rad]
float64 thrust               # T [N] along the velocity
float64 thrust_normalized    # T / T_max in [0, 1] [-]
float64 heading              # chi the controls were computed at [rad], from +x towards +y
float64 flight_path_angle    # gamma the controls were computed at [rad], positive climbing
float64 airspeed             # V the controls were computed at [m/s]
geometry_msgs/Vector3 commanded_acceleration  # virtual control u = (u_x, u_y, u_h) [m/s^2]
bool saturated               # true when a bank / load factor / thrust limit clipped the controls
