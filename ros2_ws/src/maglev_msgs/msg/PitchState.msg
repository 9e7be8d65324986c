# Ground truth of each car body's pitch at one step, for analysis (never read by controllers;
# published by the plant node with pitch: true only, one per step beside the state batches).
# Units SI; pitch nose-up positive (docs/conventions.md "Pitch"); arrays per car.

std_msgs/Header header
uint64 step                          # the state at t = step * T (as PlantState.step)
float64[] pitch                      # [rad] theta per car
float64[] pitch_rate                 # [rad/s] d theta/dt per car
