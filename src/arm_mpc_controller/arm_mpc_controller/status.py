"""The controller's status codes (~/status, /diagnostics) and halt reasons: contracts, docs/interfaces.md §Status."""

# Halt reasons ('halt_code' in /diagnostics): why the node brings the arm to rest (decelerating within the
# acceleration limits, then zero velocity).
HALT_NONE, HALT_NO_BASE, HALT_BASE_STALE, HALT_JOINT_STATE_STALE, HALT_BAD_JOINT_STATE = 0, 1, 2, 3, 4
HALT_NAMES = {HALT_NONE: "none", HALT_NO_BASE: "no_base_motion", HALT_BASE_STALE: "base_motion_stale",
              HALT_JOINT_STATE_STALE: "joint_states_stale", HALT_BAD_JOINT_STATE: "bad_joint_state"}

# The status on ~/status (std_msgs/Int8), as MoveIt Servo's StatusCode: what the command is doing this tick.
# Its text goes to /diagnostics ('status_code', 'status_text'). Table: docs/interfaces.md §Status.
STATUS_WAITING = -1                 # no joint state yet: nothing commanded
STATUS_OK = 0
STATUS_DECELERATE_FOR_SINGULARITY = 1   # J's condition number above singularity_lower_threshold, moving towards it
STATUS_DECELERATE_FOR_JOINT_LIMIT = 2   # the joint-limit damper bounds a joint
STATUS_SATURATED = 3                    # a joint commanded at its velocity limit
STATUS_HALT_NO_BASE = 10                # no base-motion estimate yet
STATUS_HALT_BASE_STALE = 11             # the base-motion estimate older than base_timeout_s
STATUS_HALT_JOINT_STATES_STALE = 12     # the joint states older than joint_state_timeout_s
STATUS_HALT_BAD_INPUT = 13              # a joint state with missing joints or non-finite values, or a failed law
STATUS_TEXT = {
    STATUS_WAITING: "waiting for joint states", STATUS_OK: "ok",
    STATUS_DECELERATE_FOR_SINGULARITY: "decelerating near a singularity",
    STATUS_DECELERATE_FOR_JOINT_LIMIT: "decelerating near a joint limit",
    STATUS_SATURATED: "saturated: a joint at its velocity limit",
    STATUS_HALT_NO_BASE: "halted: no base motion yet", STATUS_HALT_BASE_STALE: "halted: base motion stale",
    STATUS_HALT_JOINT_STATES_STALE: "halted: joint states stale", STATUS_HALT_BAD_INPUT: "halted: bad input",
}
HALT_STATUS = {HALT_NO_BASE: STATUS_HALT_NO_BASE, HALT_BASE_STALE: STATUS_HALT_BASE_STALE,
               HALT_JOINT_STATE_STALE: STATUS_HALT_JOINT_STATES_STALE, HALT_BAD_JOINT_STATE: STATUS_HALT_BAD_INPUT}
