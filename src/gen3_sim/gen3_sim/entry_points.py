"""Console entry point (setup.py): signals are noted before the node's heavy imports (usv_arm_common.entry)."""
from usv_arm_common.entry import guarded


def sim_node():
    return guarded("gen3_sim.sim_node", "main")
