# Thesis §4.3.2, safe robot-human handover: the robot finds the OCTOPUS on its table
# (Table 2), grasps it and hands it over.
name: give_octopus
description: >
  The partner asks for the octopus lying on the robot's table; the robot says it has it
  and gives it (Detect, Plan, Grasp, Give).
world:
  objects:
    - {name: octopus, area: robot}
lines:
  - name: request
    at: 1.0
    say: "Hi iCub, can you give me the OCTOPUS?"
  - name: thanks
    after_event: give.success
    delay: 0.5
    say: "Thank you!"
expect:
  - name: answer
    robot: "I have the OCTOPUS on my table\\. I will give it to you\\."
    after: request
    within: 3.0
never:
  - "I don't know"
events:
  - give.success
outcomes:
  octopus: partner_hand
