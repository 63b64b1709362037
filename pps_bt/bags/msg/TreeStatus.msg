# One tick of a behaviour tree: every node, depth first (parents before children).
# header.stamp: sim time of the tick; header.frame_id: empty.
std_msgs/Header header
string tree          # the root node's name
uint32 tick          # ticks recorded before this one on this topic
string[] names       # node names
string[] statuses    # SUCCESS, FAILURE, RUNNING or INVALID, one per node
string[] feedback    # each node's feedback_message after the tick
int32[] parents      # index of each node's parent in names (-1 for the root)
