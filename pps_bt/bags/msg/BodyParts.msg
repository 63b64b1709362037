# The body parts of one person: as perception wrote them in the OPC (/perception/people),
# or the simulator's ground truth (/truth/partner: not available to the robot).
# header.frame_id: root_link; header.stamp: sim time [s].
std_msgs/Header header
string agent                     # the agent's name (OPC) or the sim's person
string source                    # who wrote it (the entity's stamp source, or "sim")
bool present                     # the agent is currently seen
string[] parts                   # body part names (pps_bt.knowledge.BODY_PART_NAMES)
geometry_msgs/Point[] positions  # each part's centre, robot root frame [m]
float64[] confidence             # each part's detector confidence [0, 1]
