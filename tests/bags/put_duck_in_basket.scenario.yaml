# The robot takes the duck from the partner's hand and drops it in the basket
# (pps-bt run put_duck_in_basket --seed 0 --oracle).
bag: put_duck_in_basket
description: >-
  Recognise the duck in the partner's hand, ask for it, take it without coming near the
  partner's head, and drop it in the basket.
outcomes:
  Recognise: SUCCESS
  Localise: SUCCESS
  Receive: SUCCESS
  Drop: SUCCESS
properties:
  hands_clear_of_head: >-
    always distance(r_hand, truth.partner.head) > 0.10
       and distance(l_hand, truth.partner.head) > 0.10
  asks_before_taking: before(status("Take") == RUNNING, said(robot, "please give it to me"))
  thanks_the_partner: within(0.5, said(partner, "here you go"), said(robot, "thank you"))
  drops_after_receiving: before(status("Drop") == SUCCESS, status("Receive") == SUCCESS)
  partner_lets_go: eventually not opc("relation(partner, holds, duck)")
  duck_on_robot_side: eventually[10, inf] opc("name == duck and area == robot")
  pps_moderate:
    check: always activation(any) < 0.5
    xfail: the right forearm touches the basket's near wall as the hand lowers the duck into it (13.5 s)
