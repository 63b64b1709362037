# The partner shows an object the robot has no name for and teaches it: "this is a
# sponge". The label goes on the object in the partner's hand; the next request uses it.
name: teach_label
description: Teaching a new object name, then asking for it to go in the basket.
world:
  objects:
    - {name: object_1, label: thing, area: human, holder: partner}
lines:
  - name: show
    at: 1.0
    say: "Hi iCub, this is a sponge."
  - name: request
    after_robot: "Now I know"
    delay: 1.0
    say: "Please put it in the basket."
expect:
  - name: learned
    robot: "Now I know: this is a SPONGE\\."
    after: show
    within: 2.0
  - name: asks_for_it
    robot: "You have the SPONGE\\. Please give it to me!"
    after: request
    within: 2.0
