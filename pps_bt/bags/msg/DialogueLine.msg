# One line said or heard. header.stamp: when [s, sim time].
std_msgs/Header header
string speaker       # robot or partner
string text
