# What each car body's pitch sensors measure at one plant step (published by the plant node with
# pitch: true only, on its own topic beside SuspensionSensors, same step and stamp; issue 24).
# Units SI; "up" positive, pitch nose-up positive; arrays per car (index c, front car first).
# A body point x ahead of the centre moves with y_s + x theta; the front end is at x = +l_b/2,
# the rear end at x = -l_b/2 (l_b the body length; docs/conventions.md "Pitch").

std_msgs/Header header               # stamp = simulated time of the sample (= its SuspensionSensors')
uint64 step                          # plant step index k (pairs it with the SuspensionSensors of step k)
float64[] pitch_rate                 # [rad/s] per car: pitch-rate gyro, d theta/dt
float64[] body_acceleration_centre   # [m/s^2] per car: accelerometer at the body's centre (= body_acceleration)
float64[] body_acceleration_front    # [m/s^2] per car: accelerometer at the front end, x = +l_b/2
float64[] body_acceleration_rear     # [m/s^2] per car: accelerometer at the rear end, x = -l_b/2
