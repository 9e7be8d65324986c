# Health of the control loop (the LoopStatus fields) at K consecutive steps in one message,
# one per `batch_steps` steps (maglev_sim/step_batch.py). Row r is step step[r]; the status
# codes are LoopStatus.COMMAND_*.

std_msgs/Header header             # stamp = simulated time of the last row
uint64[] step                      # [K] LoopStatus.step of each row
int32[] stamp_sec                  # [K] LoopStatus.header.stamp of each row
uint32[] stamp_nanosec             # [K]
uint8[] primary_status             # [K]
uint8[] secondary_status           # [K]
float64[] primary_round_trip       # [K] [s] NaN if none
float64[] secondary_round_trip     # [K] [s]
float64[] step_wall_time           # [K] [s]
bool[] deadline_missed             # [K]
