"""What the nodes say on /diagnostics: one status per node, its keys named once here for the
nodes that write them and the analysis that reads them."""

ROLE = "role"
"""Which node of the loop wrote the status (a node name can be remapped; its role cannot)."""
PLANT, CONTROLLER, REFERENCE = "plant", "controller", "reference"

LIFECYCLE = "lifecycle"
"""The node's lifecycle state label (unconfigured, inactive, active)."""
MODE = "mode"
"""The controller's TrackingSession mode; the reference's PUBLISHING or WAITING."""
PUBLISHING, WAITING = "publishing", "waiting"
"""Reference: z_d's time runs (said at once when it starts), or it waits (for what: the
status's message)."""

PERIODS = "periods"
"""Plant: control periods so far (of closed diagnostics windows)."""
ANSWERED_IN_TIME = "answered_in_time"
"""Plant: periods whose state was answered before the next tick."""
LATENCY_KEYS = ("latency_p50_ms", "latency_p99_ms", "latency_max_ms")
"""Plant: stamp-to-torque latency of the answers."""
LOOP_DEGRADED = "loop_degraded"
LOOP_UNANSWERED = "loop_unanswered"
PLANT_FAILED = "plant_failed"
"""Plant: why it stopped integrating (MuJoCo became unstable); ERROR until configured again."""
REALTIME = "realtime"
"""Plant and controller: the scheduling their process got (`SCHED_FIFO 50`, `normal
priority`, with `memory locked` and the CPUs; nhsmc_ros.realtime)."""
