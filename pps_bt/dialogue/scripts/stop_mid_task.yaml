# The partner asks for the octopus and says "stop" while the robot reaches for it: the
# robot stops (within one control period, in a run) and says so.
name: stop_mid_task
description: A stop during a handover is always obeyed.
world:
  objects:
    - {name: octopus, area: robot}
lines:
  - name: request
    at: 1.0
    say: "Please give me the octopus"
  - name: stop
    after_robot: "I will give it to you"
    delay: 2.0
    say: "Stop!"
expect:
  - name: answer
    robot: "I will give it to you"
    after: request
    within: 2.0
  - name: stopped
    robot: "OK, I stop\\."
    after: stop
    within: 1.0
events:
  - stop
