# The objects the OPC holds at one instant. header.frame_id: root_link.
std_msgs/Header header
string[] names
string[] labels                   # recognised class ("" if none)
geometry_msgs/Point[] positions   # centres, robot root frame [m] (NaN: not localised)
geometry_msgs/Vector3[] dimensions  # extents [m] (0: unknown)
bool[] present                    # currently seen
string[] holders                  # who holds it ("partner/right_hand"; "" nobody)
