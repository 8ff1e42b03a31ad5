# The realistic world with the controllers not told the command latency: each plans as if its command acted at
# its stamp. What delay compensation is worth on Kortex's low-level path (2 ms ± 0.5 ms).
base: realistic
description: realistic, the controllers not told the 2 ms command delay (no delay compensation)
nodes:
  mpc_node:
    command_delay_s: 0.0
  ik_node:
    command_delay_s: 0.0
  dls_node:
    command_delay_s: 0.0
