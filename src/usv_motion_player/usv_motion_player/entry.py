"""Console entry points (setup.py): signals are noted before the nodes' heavy imports (usv_arm_common.entry)."""
from usv_arm_common.entry import guarded


def player_node():
    return guarded("usv_motion_player.player_node", "main")


def usv_state_estimator():
    return guarded("usv_motion_player.estimator_node", "main")
