# Deliberately too strict: shows how a failed property is reported. The plugin reports
# these as expected failures (xfail) and prints their reports at the end of the run;
# pps-bt replay BAG --check this-file prints the same.
bag: give_octopus
properties:
  hand_70cm_from_head:
    check: always distance(r_hand, partner.head) > 0.70
    xfail: the hand comes within 0.70 m of the perceived head while it offers the octopus
  given_in_15_s:
    check: eventually[0, 15] status("Give") == SUCCESS
    xfail: the give succeeds at 23.7 s
