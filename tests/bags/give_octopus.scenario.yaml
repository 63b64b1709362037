# The robot gives the octopus to the partner (pps-bt run give_octopus --seed 1 --oracle).
bag: give_octopus
tree: recorded
description: >-
  Detect, plan, grasp and give the octopus; the hand stays clear of the partner's head
  and lets go only once the partner holds the octopus.
outcomes:
  Detect: SUCCESS
  Plan: SUCCESS
  Grasp: SUCCESS
  Give: SUCCESS
properties:
  hand_clear_of_head: always distance(r_hand, partner.head) > 0.10
  hand_really_clear_of_head: always distance(r_hand, truth.partner.head) > 0.10
  forearm_clear_of_head: always distance(r_forearm, truth.partner.head) > 0.10
  release_after_partner_holds: >-
    before(status("Release") == SUCCESS,
           opc("name == octopus and relation(partner, holds, self)"))
  partner_gets_it: eventually opc("name == octopus and relation(partner, holds, self)")
  answers_within_a_second: within(1.0, said(partner, "give me"), said(robot, "I will give"))
  give_never_fails: never status("Give") == FAILURE
  partner_keeps_it: >-
    after(status("Release") == SUCCESS,
          opc("name == octopus and relation(partner, holds, self)"))
