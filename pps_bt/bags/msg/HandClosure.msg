# A hand closure command. header.stamp: when it was given [s, sim time].
std_msgs/Header header
string side        # right or left
float64 closure    # 0 open .. 1 fully closed
