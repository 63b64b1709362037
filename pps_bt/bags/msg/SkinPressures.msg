# The skin's pressed taxels in one control period (sparse: untouched taxels are 0).
# header.stamp: the control period [s, sim time].
std_msgs/Header header
string[] taxels        # taxel names (pps_bt.robot.all_taxels), pressure > 0 only
float32[] pressures    # [0, 1], 1: the skin saturates
uint32 total           # taxels of the skin (pressed or not)
