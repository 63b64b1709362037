# Thesis Tables 4.1 and 4.2 in the sim: 10 seeded dialogues per object, the receive
# (human -> robot) and give (robot -> human) trees, oracle perception. About 25 s of CPU
# per trial: spread it with --workers N or --ray ADDR.
# Run: pps-bt campaign run examples/campaigns/handover_tables.yaml --workers 4
name: handover-tables
time_limit_s: 600
trials:
  - kind: handover
    seeds: 10
    params: {task: receive}
    grid:
      object: [octopus, duck, bottle]
  - kind: handover
    seeds: 10
    params: {task: give}
    grid:
      object: [ladybug, box, bottle]
