# A tree the run started: what is needed to rebuild it for a replay.
# header.stamp: when the tree was started [s, sim time].
std_msgs/Header header
string tree           # the task's tree kind (give, receive)
string object         # the task's object
string line           # the partner line that asked for it
string recipe         # module:function that builds the tree (pps_bt.bags.playback.TreeRecipe)
