"""Console entry point (setup.py): signals are noted before the node's heavy imports (usv_arm_common.entry)."""
from usv_arm_common.entry import guarded


def observer_node():
    return guarded("uncertainty_observer.observer_node", "main")
