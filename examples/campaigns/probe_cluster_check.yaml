# Checks a backend end to end in seconds: 40 probe trials (no simulator), one that
# crashes and one that hangs until the 5 s time limit ends it.
# Run: pps-bt campaign run examples/campaigns/probe_cluster_check.yaml --ray auto
#  (or --ray ray://head:10001 for a cluster; without --ray, on local processes)
name: probe-cluster-check
time_limit_s: 5
trials:
  - kind: probe
    seeds: 40
    grid:
      p_success: [0.5, 0.9]
  - kind: probe
    seeds: [1000]
    params: {crash: true}
  - kind: probe
    seeds: [1001]
    params: {hang: true}
