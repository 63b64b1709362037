# The planner's budget against its cost (the form of thesis Fig. 5.10): the RRT*
# iterations of each modular call stepped up on the same 20 scenes, Cartesian points
# alone (as the thesis' sweep), every plan held to the independent check.
# Run: pps-bt campaign run examples/campaigns/planner_budget_sweep.yaml --workers 2
name: planner-budget-sweep
time_limit_s: 120
trials:
  - kind: planner
    seeds: 20
    params: {mode: points}
    grid:
      modular_iterations: [250, 500, 1000, 2000]
