# A threatened point of one body part (thesis Eq. 3.3), robot root frame.
# header.frame_id: root_link; header.stamp: the control period [s, sim time].
std_msgs/Header header
string side                  # right or left arm
string body_part             # hand or forearm
string link                  # the moving link carrying the taxels
float64 activation           # [0, 1]
geometry_msgs/Point point    # P_C, on the skin [m]
geometry_msgs/Vector3 normal # n_C, unit outward skin normal
bool tactile                 # true: a skin super-contact, false: visual PPS
