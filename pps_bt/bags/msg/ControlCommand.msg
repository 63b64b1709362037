# What one control period of an arm's reactive controller sent, and its bounds.
# header.stamp: the control period [s, sim time].
std_msgs/Header header
string arm                # right or left
string[] joint_names      # URDF joint names
float64[] qdot            # commanded velocity [rad/s]
float64[] lower           # velocity lower bounds of the step (PPS-reshaped) [rad/s]
float64[] upper           # velocity upper bounds [rad/s]
float64[] q_ref           # position references [rad]
string status             # how the period ended (ControlStatus name)
string message            # why, when the status is not OK
uint32 active_points      # PPS / tactile points that shaped the bounds
