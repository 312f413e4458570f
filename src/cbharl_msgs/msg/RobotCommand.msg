# An attacker's next macro-action. Published on the robot's relative topic 'command'
# (for example /attacker1/command). The simulator accepts it only while that robot
# must decide, and only if (trial, step) name a state published while it waited.

# --- generated from cbharl_sim/vocabulary.py by tools/gen_msg_constants.py; do not edit ---
uint8 ROBOT_ATTACKER1=0
uint8 ROBOT_ATTACKER2=1
uint8 ROBOT_DEFENDER=2
uint8 ROBOT_GOALIE=3
uint8 ACTION_WAIT=0
uint8 ACTION_GET_BALL=1
uint8 ACTION_DRIBBLE_TO_GOAL=2
uint8 ACTION_DODGE_LEFT=3
uint8 ACTION_DODGE_RIGHT=4
uint8 ACTION_KICK_TO_GOAL=5
uint8 ACTION_PASS=6
uint8 ACTION_SUPPORT=7
uint8 ACTION_NONE=255
# --- end generated ---

uint8 robot_id    # ROBOT_ATTACKER1 or ROBOT_ATTACKER2
uint8 action      # one of the ACTION_* constants (not ACTION_NONE)
uint32 trial      # FieldState.trial of the state this command answers
uint32 step       # FieldState.step of the state this command answers
