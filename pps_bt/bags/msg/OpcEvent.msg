# One change of the robot's working memory (pps_bt.knowledge.OPC).
# header.stamp: the change's time on the store clock (sim time).
std_msgs/Header header
float64 time_s       # the change's time [s] exactly as the store stamped it (header: in ns)
uint64 seq           # the store's change order (0 for kind "present")
string kind          # added, changed, removed, or present (held when recording began)
uint64 id            # the entity's id in the store
string name          # the entity's name
string entity_kind   # object, bodypart, agent, action or relation
string[] changed     # top-level fields that changed (for "changed")
string payload       # the entity after the change (as removed, for "removed"), JSON
string source        # who wrote it ("lifetime" for an expiry)
