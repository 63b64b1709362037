# The sim clock of one control period, exactly (header.stamp rounds it to ns): a replay
# runs on the very same clock values, so time comparisons in the code decide alike.
std_msgs/Header header
float64 time_s     # [s, sim time]
