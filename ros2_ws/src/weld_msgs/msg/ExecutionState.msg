# What the driver is doing with the current weld trajectory.

std_msgs/Header header

uint8 STATE_UNKNOWN=0
uint8 STATE_IDLE=1           # no plan, torque off or holding
uint8 STATE_WAITING_START=2  # a valid plan is loaded; waiting for /weld/start
uint8 STATE_EXECUTING=3      # following the trajectory
uint8 STATE_DONE=4           # the last trajectory finished
uint8 STATE_ABORTED=5        # stopped by a fault; reason says which
uint8 STATE_ESTOP=6          # /weld/estop is true: motion and arc stopped until cleared

uint8 state                  # one of STATE_*
float32 progress             # [0..1] fraction of the trajectory's duration executed
float64 time_from_start      # [s] position in the trajectory
float64 following_error      # [rad] largest |commanded - measured| joint angle now
builtin_interfaces/Time plan_stamp  # header.stamp of the WeldTrajectory being executed
string reason                # why ABORTED or ESTOP, or ''
