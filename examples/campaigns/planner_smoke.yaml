# Two planner modes on the same 10 tabletop scenes (thesis §5.3.1): the planner as it
# ships against the thesis' plan of Cartesian points alone, both held to the independent
# check. Run: pps-bt campaign run examples/campaigns/planner_smoke.yaml --workers 2
name: planner-smoke
description: the shipped planner and the points-only baseline on 10 scenes
time_limit_s: 120
trials:
  - kind: planner
    seeds: 10
    grid:
      mode: [proposed, points]
