# A request for an object the robot does not know, then one it knows but cannot find,
# then a valid request: the robot refuses the first two politely and acts on the third.
name: unknown_object
description: The robot refuses what it does not know and never acts on a guess.
world:
  objects:
    - {name: octopus, area: robot}
lines:
  - name: banana
    at: 1.0
    say: "Hi iCub, can you give me the banana?"
  - name: bottle
    after_robot: "I don't know what a BANANA is"
    delay: 1.0
    say: "Then give me the bottle."
  - name: octopus
    after_robot: "I don't know where the BOTTLE is"
    delay: 1.0
    say: "OK, give me the octopus please."
  - name: giberish
    after_robot: "I will give it to you"
    delay: 0.5
    say: "asdf qwer"
expect:
  - name: refuse_banana
    robot: "I don't know what a BANANA is\\."
    after: banana
    within: 2.0
  - name: no_bottle
    robot: "I don't know where the BOTTLE is\\."
    after: bottle
    within: 2.0
  - name: give_octopus
    robot: "I have the OCTOPUS on my table\\. I will give it to you\\."
    after: octopus
    within: 2.0
  - name: not_understood
    robot: "did not understand"
    after: giberish
    within: 2.0
