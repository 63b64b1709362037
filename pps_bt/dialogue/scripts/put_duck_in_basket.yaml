# Thesis §4.3.1, safe human-robot handover: the partner holds the DUCK; the robot takes
# it from the partner's hand and drops it in the basket.
name: put_duck_in_basket
description: >
  The partner asks for help putting the duck in the basket; the robot sees the duck in
  the partner's hand, asks for it, receives it and drops it (Recognise, Localise,
  Receive, Drop).
world:
  objects:
    - {name: duck, area: human, holder: partner}
lines:
  - name: request
    at: 1.0
    say: "Hi iCub, help me put the DUCK in the basket!"
  - name: offer
    after_robot: "please give it to me"
    delay: 1.0
    say: "Here you go."
expect:
  - name: answer
    robot: "I don't have the DUCK\\. You have the DUCK\\. Please give it to me!"
    after: request
    within: 3.0
events:
  - receive.success
  - drop.success
outcomes:
  duck: basket
