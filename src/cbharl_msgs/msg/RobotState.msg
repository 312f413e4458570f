# One robot on the field, as seen by the simulator (perception is noiseless).

# --- generated from cbharl_sim/vocabulary.py by tools/gen_msg_constants.py; do not edit ---
uint8 TEAM_ATTACKERS=0
uint8 TEAM_OPPONENTS=1
# --- end generated ---

string name                     # robot name, also its namespace: attacker1, attacker2, defender, goalie
uint8 team                      # TEAM_* constant
geometry_msgs/Point position    # centre of the robot in frame 'field' [m]; z is always 0
float64 heading                 # yaw in frame 'field' [rad], 0 along +x, counter-clockwise positive
bool has_ball                   # true while this robot holds the ball under its chin
uint8 action                    # current macro-action (RobotCommand ACTION_*), ACTION_NONE if none
bool must_decide                # true when the robot's action ended and it waits for a command
uint32 decision_step            # step at which the robot started waiting (valid when must_decide)
