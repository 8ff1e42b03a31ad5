"""Console entry points (setup.py): signals are noted before the node's heavy imports (usv_arm_common.entry)."""
from usv_arm_common.entry import guarded


def mpc_node():
    return guarded("arm_mpc_controller.controller_node", "main_mpc")


def ik_node():
    return guarded("arm_mpc_controller.controller_node", "main_ik")


def dls_node():
    return guarded("arm_mpc_controller.controller_node", "main_dls")
