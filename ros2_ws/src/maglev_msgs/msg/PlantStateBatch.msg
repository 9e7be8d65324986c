# Ground truth of the plant (the PlantState fields) at K consecutive steps in one message:
# the plant publishes one per `batch_steps` steps (and the rest at the end of a run), so
# the recorder gets every step without one publication per step. Row r is step step[r].
# Per-magnet, per-car and per-link arrays hold K rows, row-major: element j of row r is at
# [r * width + j], width n_magnets, n_cars or n_links (maglev_sim/step_batch.py; the bag
# reader gives the rows back as per-step /maglev/state arrays). Units as in PlantState.

std_msgs/Header header             # stamp = simulated time of the last row
uint32 n_magnets                   # M*N
uint32 n_cars                      # M
uint32 n_links                     # M*N secondary links
uint64[] step                      # [K] PlantState.step of each row (the state at t = step * T)
int32[] stamp_sec                  # [K] PlantState.header.stamp of each row
uint32[] stamp_nanosec             # [K]
float64[] guideway_displacement    # [K * n_magnets] [m] y_i
float64[] guideway_velocity        # [K * n_magnets] [m/s]
float64[] primary_displacement     # [K * n_magnets] [m] y_p
float64[] primary_velocity         # [K * n_magnets] [m/s]
float64[] secondary_displacement   # [K * n_cars] [m] y_s
float64[] secondary_velocity       # [K * n_cars] [m/s]
float64[] primary_force_command    # [K * n_magnets] [N]
float64[] primary_force            # [K * n_magnets] [N] realised
float64[] secondary_force_command  # [K * n_links] [N]
float64[] secondary_force          # [K * n_links] [N] realised
float64[] beam_deflection          # [K * n_magnets] [m] flexible guideway (empty: rigid)
uint32[] loaded_span_count         # [K] how many loaded spans each row has (empty: rigid)
uint32[] loaded_spans              # the rows' loaded spans, concatenated row by row
float64[] midspan_deflection       # [m] their midspan deflections, same order
