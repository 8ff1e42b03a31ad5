# The realistic world for real-time runs on a small computer: the observer and the controllers are told the
# command latency as a user measures it on their own machine (stamp to effect at the drive), not the drive's
# 2 ms alone. On the 2-core machine the experiments run on, with the six processes of the graph (sim, player,
# estimator, observer, controller, recorder) sharing the CPUs, the sim measured the commands' age on arrival at
# p50 6 ms / p99 31 ms (`command_latency_ms_p50`/`_p99` in its /diagnostics, run_experiment.py --world realistic
# --mode realtime --scenario open_sea --controller mpc): 6 ms + the drive's 2 ms.
base: realistic
description: realistic, with the command latency measured in real time on a 2-core machine (8 ms) told to the observer and the controllers
nodes:
  mpc_node:
    command_delay_s: 0.008
  ik_node:
    command_delay_s: 0.008
  dls_node:
    command_delay_s: 0.008
  observer_node:
    command_delay_s: 0.008
